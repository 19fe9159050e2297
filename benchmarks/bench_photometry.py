#!/usr/bin/env python3
"""Photometry lookup speed: 1e6 intensity_hv / intensity_dir lookups on the shipped samples.

    .venv/bin/python benchmarks/bench_photometry.py
"""
from __future__ import annotations

import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from ledsim.photometry import load_photometry  # noqa: E402


def best_of(fn, n=5):
    times = []
    for _ in range(n):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return min(times)


def main() -> int:
    rng = np.random.default_rng(0)
    n = 1_000_000
    h, v = rng.uniform(-30, 30, n), rng.uniform(-10, 10, n)
    d = rng.normal(size=(n, 3))
    for name in ("low_beam_r112.ies", "hd_module_base.ies", "street_light.ies", "street_light.ldt"):
        p = load_photometry(ROOT / "photometry" / name)
        t_hv = best_of(lambda: p.intensity_hv(h, v))
        t_dir = best_of(lambda: p.intensity_dir(d))
        print(f"{name:<24} type {p.photometric_type}  1e6 intensity_hv {t_hv * 1e3:7.1f} ms   "
              f"1e6 intensity_dir {t_dir * 1e3:7.1f} ms")
    return 0


if __name__ == "__main__":
    sys.exit(main())

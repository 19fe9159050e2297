#!/usr/bin/env python3
"""Cost per 1080p image of ledsim.camera's steps (docs/camera.md), on a random HDR image.

    .venv/bin/python benchmarks/bench_camera.py [--repeat 3]

Prints seconds per image: the clean encoding, glare alone, the sensor alone (RGGB and no CFA), and
glare + sensor + ISP + encoding with the prototype rig.
"""
from __future__ import annotations

import argparse
import dataclasses
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from ledsim.camera.lens_glare import apply_glare  # noqa: E402
from ledsim.render.outputs import camera_ldr  # noqa: E402
from ledsim.rig import Rig  # noqa: E402


def _time(fn, repeat: int) -> float:
    fn(0)                                            # warm-up: kernel / fixed-pattern caches
    t = time.perf_counter()
    for i in range(repeat):
        fn(i + 1)
    return (time.perf_counter() - t) / repeat


def main() -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument("--repeat", type=int, default=3)
    a = ap.parse_args()
    hdr = np.random.default_rng(0).lognormal(-2, 2, (1080, 1920, 3)).astype(np.float32)
    proto = Rig.load("prototype")
    no_glare = dataclasses.replace(proto, glare=dataclasses.replace(proto.glare, tail_fraction=0.0, core_sigma_px=0.0))
    no_cfa = dataclasses.replace(no_glare, sensor=dataclasses.replace(proto.sensor, cfa="none"))
    rows = {
        "clean encoding": lambda s: camera_ldr(hdr, 5.0, None, s),
        "glare only": lambda s: apply_glare(hdr, proto.glare, 120.0),
        "sensor + ISP (RGGB)": lambda s: camera_ldr(hdr, 5.0, no_glare, s),
        "sensor + ISP (no CFA)": lambda s: camera_ldr(hdr, 5.0, no_cfa, s),
        "glare + sensor + ISP (prototype rig)": lambda s: camera_ldr(hdr, 5.0, proto, s),
    }
    for name, fn in rows.items():
        print(f"{name:<40} {_time(fn, a.repeat):.3f} s per 1080p image")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

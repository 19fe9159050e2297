"""Salt noise of the demo street at candidate `make demo` settings: how many pixels are fireflies.

    python benchmarks/bench_demo_noise.py                 # 960x540, the candidates below
    python benchmarks/bench_demo_noise.py --width 1920 --height 1080 --only "--spp 16 --ego-spp 16"

A firefly is a pixel whose luminance is above 10x the median of its 5x5 neighbourhood (a viewer
sees it as a speck). Reported per illumination (the checker and the high beams) over every pixel
and over the building (wall) pixels, with the wall-clock and CPU time of the whole `ledsim render`
run (CPU seconds are the steadier cost on a shared machine).
Writes benchmarks/results/demo_noise.json.
"""
import argparse
import json
import resource
import shlex
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
from scipy.ndimage import median_filter

from ledsim.io import read_exr, read_png
from ledsim.semantics import CLASSES
from ledsim.spectra import luminance

HERE = Path(__file__).resolve().parent
SCENE = HERE.parent / "scenes" / "demo_street.xml"
CANDIDATES = ["--spp 16", "--spp 16 --ego-spp 16", "--spp 64 --ego-spp 16",
              "--spp 16 --ego-spp 16 --denoise scene-lights", "--spp 64 --ego-spp 64"]
BUILDING = [name for name, _ in CLASSES].index("building")
RATIO, WINDOW = 10.0, 5


def firefly_mask(lum: np.ndarray) -> np.ndarray:
    return lum > RATIO * median_filter(lum, size=WINDOW, mode="nearest")


def luminance_of(exr: dict) -> np.ndarray:
    return luminance(np.stack([exr["R"], exr["G"], exr["B"]], -1))


def _child_cpu_s() -> float:
    use = resource.getrusage(resource.RUSAGE_CHILDREN)
    return use.ru_utime + use.ru_stime


def measure(args_text: str, width: int, height: int) -> dict:
    with tempfile.TemporaryDirectory() as tmp:
        out = Path(tmp) / "demo"
        cmd = [sys.executable, "-m", "ledsim", "render", str(SCENE), "-p", "checker0.5", "-p", "hb",
               "--width", str(width), "--height", str(height), "--no-preview", "-q", "--out", str(out),
               *shlex.split(args_text)]
        t0, c0 = time.perf_counter(), _child_cpu_s()
        subprocess.run(cmd, check=True)
        seconds, cpu = time.perf_counter() - t0, _child_cpu_s() - c0
        walls = read_png(out / "semantic_segmentation.png") == BUILDING
        row = {"args": args_text, "width": width, "height": height, "wall_s": round(seconds, 1),
               "cpu_s": round(cpu, 1)}
        for ill in ("checker0.5", "hb"):
            flies = firefly_mask(luminance_of(read_exr(out / ill / "hdr_color.exr")))
            row[ill] = {"fireflies_pct": round(100 * float(flies.mean()), 3),
                        "wall_fireflies_pct": round(100 * float(flies[walls].mean()), 3)}
    print(json.dumps(row), flush=True)
    return row


if __name__ == "__main__":
    ap = argparse.ArgumentParser()
    ap.add_argument("--width", type=int, default=960)
    ap.add_argument("--height", type=int, default=540)
    ap.add_argument("--only", action="append", help="one candidate's render options (repeatable)")
    ap.add_argument("--name", default=None, help="results file (default: demo_noise_<width>.json)")
    a = ap.parse_args()
    results = HERE / "results" / (a.name or f"demo_noise_{a.width}.json")
    rows = []
    for c in a.only or CANDIDATES:
        rows.append(measure(c, a.width, a.height))
        results.write_text(json.dumps(rows, indent=1) + "\n")   # each row kept as it comes

"""Where `make demo`'s set-up time goes: the venv, pip's resolve + download per package, the install.

    python benchmarks/bench_setup.py --demo-only --rounds 1 --installer uv --name setup_demo_uv.json
    python benchmarks/bench_setup.py --installer pip     # both steps with pip, cold + warm: setup_pip.json
    python benchmarks/bench_setup.py --quick             # the Makefile's demo step, one round

Each round makes a new venv in a temporary folder and runs the set-up steps in it: the demo's
(``-e .[denoise]``: what the render needs) and, unless --demo-only, the rest (depth, test, ray).
All rounds share one private cache (PIP_CACHE_DIR / UV_CACHE_DIR), empty at the first round, so
a second round shows what a warm cache saves. For every step: wall-clock and CPU seconds (user +
sys of the installer and its children); for pip, per package the seconds from its "Collecting"
line to the next one (resolving + downloading it), the MB it downloaded and the MB it took from
the cache, and the install phase's seconds.
Installers: ``uv`` (what the Makefile runs: ``pip install uv`` first, timed, then ``uv pip install``
for the demo's step; uv reads no pip.conf, so the rest, with torch, is pip's), ``pip`` (the venv's
own pip for both steps) and ``pip-upgraded`` (``pip install --upgrade pip`` first, timed).
Writes benchmarks/results/<--name> (default setup_<installer>.json).
"""
import argparse
import json
import os
import re
import resource
import subprocess
import sys
import tempfile
import time
from datetime import datetime
from pathlib import Path

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE))
import options  # noqa: E402
REPO = HERE.parent
DEMO_EXTRAS, TEST_EXTRAS = "[denoise]", "[depth,test,ray,denoise]"   # the Makefile's two steps
STAMP = re.compile(r"^(\d{4}-\d\d-\d\dT\d\d:\d\d:\d\d,\d{3}) (.*)$")
SIZE = re.compile(r"\(([\d.]+) (kB|MB|GB)\)")
UNIT_MB = {"kB": 1e-3, "MB": 1.0, "GB": 1e3}


def child_cpu_s() -> float:
    use = resource.getrusage(resource.RUSAGE_CHILDREN)
    return use.ru_utime + use.ru_stime


def timed(step: str, cmd: list[str], env: dict) -> dict:
    t0, c0 = time.perf_counter(), child_cpu_s()
    subprocess.run(cmd, check=True, env=env, stdout=subprocess.DEVNULL)
    return {"step": step, "wall_s": round(time.perf_counter() - t0, 1), "cpu_s": round(child_cpu_s() - c0, 1)}


def log_events(log: Path) -> list[tuple[float, str]]:
    events = []
    for line in log.read_text(errors="replace").splitlines():
        m = STAMP.match(line)
        if m:
            events.append((datetime.strptime(m[1], "%Y-%m-%dT%H:%M:%S,%f").timestamp(), m[2].strip()))
    return events


def megabytes(text: str) -> float:
    size = SIZE.search(text)
    return float(size[1]) * UNIT_MB[size[2]] if size else 0.0


def pip_breakdown(log: Path) -> dict:
    """Per package: seconds from its 'Collecting' line to the next, MB downloaded / from the cache;
    the install phase's seconds (from 'Installing collected packages' to the log's end)."""
    events = log_events(log)
    packages, current, install_start = [], None, None
    for t, text in events:
        collecting, installing = text.startswith("Collecting "), text.startswith("Installing collected packages")
        if (collecting or installing) and current:
            current["resolve_download_s"] = round(t - current.pop("t"), 2)
            packages.append(current)
            current = None
        if collecting:
            current = {"package": text.split()[1], "t": t, "mb": 0.0, "cached_mb": 0.0}
        elif installing:
            install_start = t
        elif current and text.startswith("Downloading"):
            current["mb"] += megabytes(text)
        elif current and text.startswith("Using cached"):
            current["cached_mb"] += megabytes(text)
    packages.sort(key=lambda p: -p["resolve_download_s"])
    return {"install_s": round(events[-1][0] - install_start, 1) if install_start else 0.0,
            "downloaded_mb": round(sum(p["mb"] for p in packages), 1),
            "cached_mb": round(sum(p["cached_mb"] for p in packages), 1),
            "slowest": [{**p, "mb": round(p["mb"], 1), "cached_mb": round(p["cached_mb"], 1)} for p in packages[:12]]}


def install_step(installer: str, venv: Path, extras: str, env: dict, log: Path) -> dict:
    py = str(venv / "bin" / "python")
    if installer == "uv" and extras == DEMO_EXTRAS:
        return timed(f"uv pip install -e .{extras}", [str(venv / "bin" / "uv"), "pip", "install", "-q", "--python", py,
                                                      "-e", f"{REPO}{extras}"], env)
    log.unlink(missing_ok=True)
    row = timed(f"pip install -e .{extras}", [py, "-m", "pip", "install", "-q", "--log", str(log),
                                             "-e", f"{REPO}{extras}"], env)
    return {**row, **pip_breakdown(log)}


def one_round(installer: str, cache: Path, demo_only: bool, label: str) -> dict:
    env = {**os.environ, "PIP_CACHE_DIR": str(cache / "pip"), "UV_CACHE_DIR": str(cache / "uv")}
    with tempfile.TemporaryDirectory() as tmp:
        venv = Path(tmp) / "venv"
        py = str(venv / "bin" / "python")
        steps = [timed("python -m venv", [sys.executable, "-m", "venv", str(venv)], env)]
        if installer == "pip-upgraded":
            steps.append(timed("pip install --upgrade pip", [py, "-m", "pip", "install", "-q", "--upgrade", "pip"], env))
        if installer == "uv":
            steps.append(timed("pip install uv", [py, "-m", "pip", "install", "-q", "uv"], env))
        for extras in [DEMO_EXTRAS] + ([] if demo_only else [TEST_EXTRAS]):
            steps.append(install_step(installer, venv, extras, env, Path(tmp) / "pip.log"))
    row = {"installer": installer, "round": label, "steps": steps,
           "total_wall_s": round(sum(s["wall_s"] for s in steps), 1),
           "total_cpu_s": round(sum(s["cpu_s"] for s in steps), 1)}
    print(json.dumps(row), flush=True)
    return row


def build_parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--installer", choices=["uv", "pip", "pip-upgraded"], default="uv")
    ap.add_argument("--rounds", type=options.positive_int, default=2,
                    help="rounds on one cache: the first cold, the next warm")
    ap.add_argument("--demo-only", action="store_true", help="only the demo's step")
    ap.add_argument("--quick", action="store_true", help="--demo-only --rounds 1")
    ap.add_argument("--name", type=options.results_name, default=None,
                    help="results file in benchmarks/results/ (default setup_<installer>.json)")
    return ap


if __name__ == "__main__":
    a = build_parser().parse_args()
    if a.quick:
        a.demo_only, a.rounds = True, 1
    with tempfile.TemporaryDirectory() as tmp:
        rows = [one_round(a.installer, Path(tmp), a.demo_only, "cold" if k == 0 else "warm") for k in range(a.rounds)]
    (HERE / "results" / (a.name or f"setup_{a.installer}.json")).write_text(json.dumps(rows, indent=1) + "\n")

"""Dataset generation throughput, overhead over the bare engine, disk use and memory.

    .venv/bin/python benchmarks/bench_dataset.py                 # 1080p, 32 spp, 2 frames; 500 tiny frames
    .venv/bin/python benchmarks/bench_dataset.py --frames 2 --mem-frames 100   # quicker

A frame = pattern + high beam + all ground truth. Measured, each in a fresh process:
1. bare engine: the same frames' scenes loaded with the same renderer, then only ``mi.render``
   (same spp, seed, sensor) per illumination is timed, and the image pulled to numpy;
2. ``generate`` with 1 worker and with 2 workers (wall time, including worker start-up);
3. bytes on disk per frame with the hard links (unique inodes) and without (every path);
4. RSS of one worker over many frames at tiny resolution (fixed scenes, a new scene per frame).
Writes benchmarks/results/bench_dataset.json and prints a Markdown table.
"""
from __future__ import annotations

import argparse
import json
import os
import platform
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))


def _config(path: Path, args, frames: int) -> Path:
    text = f"""
seed = 1
frames_per_map = {frames}
width = {args.width}
height = {args.height}
spp = {args.spp}
[illuminations]
HB = "hb"
Pattern = "checker0.5"
[[maps]]
name = "{args.map}"
split = "train"
map = "{args.map}"
"""
    path.write_text(text)
    return path


def bare(cfg_path: str) -> dict:
    """Only mi.render of each frame's loaded scene, per illumination."""
    import mitsuba as mi
    import numpy as np

    from ledsim.dataset import FrameWorker, load_config, plan
    from ledsim.dataset.config import frame_seed  # noqa: F401
    from ledsim.dataset.frame_scene import frame_scene
    from ledsim.render.renderer import RenderSettings

    cfg = load_config(cfg_path)
    w = FrameWorker(cfg, tempfile.mkdtemp())
    times = []
    for job in plan(cfg):
        m = w.maps[(job.split, job.map_name)]
        scene = frame_scene(m, job.index, job.seed, dataset_seed=cfg.seed)
        r = w.make_renderer(scene, RenderSettings(spp=cfg.spp, seed=job.seed, max_depth=cfg.max_depth,
                                                  ambient_lux=cfg.ambient_lux, variant=w.variant))
        per = {}
        for folder, ill in w.illuminations.items():
            r.illuminate(ill)
            t0 = time.perf_counter()
            img = mi.render(r.loaded.scene, sensor=r.loaded.sensor, spp=cfg.spp, seed=job.seed)
            np.asarray(img)
            per[folder] = time.perf_counter() - t0
        times.append(per)
        print(json.dumps({"bare_frame": job.id, **per}), file=sys.stderr, flush=True)
    w.close()
    return {"frames": times, "total_s": sum(sum(p.values()) for p in times)}


def gen(cfg_path: str, root: str, workers: int) -> dict:
    from ledsim.dataset import generate, load_config

    t0 = time.perf_counter()
    s = generate(load_config(cfg_path), root, workers=workers, progress=False, log=lambda m: None)
    wall = time.perf_counter() - t0
    assert s.complete, s.text()
    recs = [json.loads(x) for x in (Path(root) / "manifest.jsonl").read_text().splitlines()]
    return {"wall_s": wall, "frames": len(recs), "frame_total_s": [r["stats"]["total_s"] for r in recs],
            "render_s": [r["stats"]["render_s"] for r in recs]}


def disk(root: Path) -> dict:
    seen, unique, paths, n_frames = set(), 0, 0, 0
    for p in root.rglob("*"):
        if p.is_file() and p.parent != root:
            st = p.stat()
            paths += st.st_size
            if (st.st_dev, st.st_ino) not in seen:
                seen.add((st.st_dev, st.st_ino))
                unique += st.st_size
    n_frames = sum(1 for _ in root.glob("*/*/*/ldr_color/*.png")) // 2
    return {"frames": n_frames, "bytes_with_links": unique / n_frames, "bytes_without_links": paths / n_frames}


def memory(n: int) -> dict:
    """RSS of a FrameWorker over n tiny frames of fixed scenes (a new Mitsuba scene per frame)."""
    from ledsim.dataset import FrameWorker, plan
    from ledsim.dataset.config import parse_config

    data = {"seed": 0, "frames_per_map": n // 2, "width": 32, "height": 18, "spp": 1,
            "maps": [{"name": "wall", "split": "train", "scene": str(REPO / "scenes/wall.xml"),
                      "vary": {"distance": [5.0, 40.0]}},
                     {"name": "road", "split": "test", "scene": str(REPO / "scenes/flat_road.xml"),
                      "vary": {"reflectance": [0.05, 0.15]}}]}
    cfg = parse_config(data, REPO)
    root = tempfile.mkdtemp(prefix="ledsim-bench-mem-")
    w = FrameWorker(cfg, root)

    def rss_mb():
        for line in open("/proc/self/status"):
            if line.startswith("VmRSS:"):
                return int(line.split()[1]) / 1024
        return float("nan")

    samples = []
    t0 = time.perf_counter()
    for k, job in enumerate(plan(cfg)):
        w.run(job)
        if k % 50 == 0 or k == n - 1:
            samples.append((k + 1, round(rss_mb(), 1)))
    dt = time.perf_counter() - t0
    w.close()
    shutil.rmtree(root, ignore_errors=True)
    return {"frames": n, "rss_mb": samples, "seconds": dt}


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--frames", type=int, default=2, help="frames at full resolution per run (default 2)")
    ap.add_argument("--width", type=int, default=1920)
    ap.add_argument("--height", type=int, default=1080)
    ap.add_argument("--spp", type=int, default=32)
    ap.add_argument("--map", default="urban_grid")
    ap.add_argument("--mem-frames", type=int, default=500)
    ap.add_argument("--part", choices=("all", "bare", "gen", "memory", "table"), default="all",
                    help="one part (used internally); 'table' reprints the table of --out")
    ap.add_argument("--cfg"), ap.add_argument("--root"), ap.add_argument("--workers", type=int)
    ap.add_argument("--out", default=str(REPO / "benchmarks/results/bench_dataset.json"))
    args = ap.parse_args()
    if args.part == "bare":
        print(json.dumps(bare(args.cfg)))
        return 0
    if args.part == "gen":
        print(json.dumps(gen(args.cfg, args.root, args.workers)))
        return 0
    if args.part == "memory":
        print(json.dumps(memory(args.mem_frames)))
        return 0
    if args.part == "table":
        res = json.loads(Path(args.out).read_text())
        print(table(res, res["settings"]["frames"]))
        return 0

    tmp = Path(tempfile.mkdtemp(prefix="ledsim-bench-"))
    cfg = _config(tmp / "bench.toml", args, args.frames)

    def sub(*extra):
        out = subprocess.run([sys.executable, __file__, *extra], check=True, stdout=subprocess.PIPE, text=True)
        return json.loads(out.stdout.strip().splitlines()[-1])

    res = {"machine": {"cpus": os.cpu_count(), "python": platform.python_version(),
                       "load_avg_start": os.getloadavg()},
           "settings": {"width": args.width, "height": args.height, "spp": args.spp, "frames": args.frames,
                        "map": args.map}}
    t = time.time()
    res["bare"] = sub("--part", "bare", "--cfg", str(cfg))
    print(f"bare engine done ({time.time() - t:.0f} s)", file=sys.stderr, flush=True)
    for n in (1, 2):
        root = tmp / f"ds{n}"
        res[f"workers{n}"] = sub("--part", "gen", "--cfg", str(cfg), "--root", str(root), "--workers", str(n))
        print(f"{n} worker(s) done ({time.time() - t:.0f} s)", file=sys.stderr, flush=True)
    res["disk"] = disk(tmp / "ds1")
    identical = all((tmp / "ds1" / p.relative_to(tmp / "ds2")).read_bytes() == p.read_bytes()
                    for p in (tmp / "ds2").rglob("*") if p.is_file() and p.name != "manifest.jsonl")
    res["identical_1_vs_2_workers"] = identical
    if args.mem_frames:
        res["memory"] = sub("--part", "memory", "--mem-frames", str(args.mem_frames))
    res["machine"]["load_avg_end"] = os.getloadavg()
    shutil.rmtree(tmp, ignore_errors=True)

    res["table"] = table(res, args.frames)
    Path(args.out).parent.mkdir(parents=True, exist_ok=True)
    Path(args.out).write_text(json.dumps(res, indent=2) + "\n")
    print(res["table"])
    return 0


def table(res: dict, n: int) -> str:
    bare_total = res["bare"]["total_s"]
    lines = ["| run | wall s | frames/h | wall / bare | worker s per frame | of which mi.render | worker / bare |",
             "|---|---|---|---|---|---|---|",
             f"| bare mi.render (HB + Pattern) | {bare_total:.1f} | {n / bare_total * 3600:.0f} | 1.00 | "
             f"{bare_total / n:.1f} | {bare_total / n:.1f} | 1.00 |"]
    for k in (1, 2):
        r = res[f"workers{k}"]
        per = sum(r["frame_total_s"]) / n
        rend = sum(sum(x.values()) for x in r["render_s"]) / n
        lines.append(f"| generate, {k} worker{'s' if k > 1 else ''} | {r['wall_s']:.1f} | "
                     f"{n / r['wall_s'] * 3600:.0f} | {r['wall_s'] / bare_total:.2f} | {per:.1f} | {rend:.1f} | "
                     f"{per / (bare_total / n):.2f} |")
    d = res["disk"]
    lines.append(f"\nbytes per frame: {d['bytes_with_links'] / 1e6:.2f} MB with hard links, "
                 f"{d['bytes_without_links'] / 1e6:.2f} MB without; 1 vs 2 workers identical: "
                 f"{res['identical_1_vs_2_workers']}")
    if "memory" in res:
        lines.append("RSS (frames, MB): " + ", ".join(f"{a}: {b}" for a, b in res["memory"]["rss_mb"]))
    return "\n".join(lines)


if __name__ == "__main__":
    sys.exit(main())

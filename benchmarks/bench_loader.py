"""led_depth's loader: images/s reading ldr_color as written vs recomposing the input from the HDR
components (led_depth/inputs.py), from disk and from the in-memory component cache.

    python benchmarks/bench_loader.py                      # 4 highway frames, 320x180, both rigs
    python benchmarks/bench_loader.py --width 640 --height 360 --frames 8

Makes a small dataset (``HB``, ``Pattern``, ``Scene = "scene-lights"``, 1 spp: the images' content
does not change the loader's cost) per rig: nsdd (clean camera) and prototype (lens glare + sensor
noise). Each row: DepthDataset samples (image, depth, validity at the full frame) of the HB and
Pattern frames, the best of ``--repeats`` passes; "cached" rows time a pass after one that filled
the cache. Wall time of this process on a shared machine. Writes benchmarks/results/loader.json.
"""
import argparse
import json
import platform
import tempfile
import time
from pathlib import Path

ROWS = {   # row -> (input spec or None, component cache)
    "ldr_color.png (today)": (None, False),
    "spec default, disk": ({}, False),
    "spec k_ego=0.5 (reads S), disk": ({"k_ego": 0.5}, False),
    "spec k_ego=0.5, cached": ({"k_ego": 0.5}, True),
    "spec log, cached": ({"k_ego": 0.5, "camera": "log"}, True),
}


def make_dataset(root: Path, rig: str, args) -> None:
    from ledsim.dataset import generate, load_config

    cfg = root.with_suffix(".toml")
    cfg.write_text(f'seed = 1\nframes_per_map = {args.frames}\nwidth = {args.width}\nheight = {args.height}\n'
                   f'spp = 1\nrig = "{rig}"\n[illuminations]\nHB = "hb"\nPattern = "checker0.5"\n'
                   f'Scene = "scene-lights"\n[[maps]]\nname = "hw"\nsplit = "train"\nmap = "highway"\n')
    s = generate(load_config(cfg), root, workers=1, progress=False, log=lambda m: None)
    assert s.complete, s.text()


def images_per_s(root: Path, spec, cache: bool, repeats: int) -> float:
    from led_depth.data import DepthDataset, index_frames
    from led_depth.inputs import input_loader
    from led_depth.protocol import Protocol

    frames = index_frames(root, "HB", "train") + index_frames(root, "Pattern", "train")
    ds = DepthDataset(frames, Protocol(crop=None, size=None), inputs=input_loader(spec, cache=cache))
    if cache:
        [ds[i] for i in range(len(ds))]
    best = float("inf")
    for _ in range(repeats):
        t0 = time.perf_counter()
        for i in range(len(ds)):
            ds[i]
        best = min(best, time.perf_counter() - t0)
    return len(ds) / best


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--width", type=int, default=320)
    ap.add_argument("--height", type=int, default=180)
    ap.add_argument("--frames", type=int, default=4)
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--out", default=str(Path(__file__).parent / "results" / "loader.json"))
    args = ap.parse_args()
    import torch

    torch.set_num_threads(1)
    result = {"command": "python benchmarks/bench_loader.py " + f"--width {args.width} --height {args.height} "
                         f"--frames {args.frames} --repeats {args.repeats}",
              "machine": platform.processor() or platform.machine(), "images_per_s": {}}
    with tempfile.TemporaryDirectory() as tmp:
        for rig in ("nsdd", "prototype"):
            root = Path(tmp) / rig
            make_dataset(root, rig, args)
            rows = {name: round(images_per_s(root, spec, cache, args.repeats), 1) for name, (spec, cache) in ROWS.items()}
            result["images_per_s"][rig] = rows
            print(rig, json.dumps(rows, indent=1))
    Path(args.out).write_text(json.dumps(result, indent=2) + "\n")


if __name__ == "__main__":
    main()

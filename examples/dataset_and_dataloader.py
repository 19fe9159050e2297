"""A tiny dataset from a TOML config, then a torch DataLoader over led_depth's DepthDataset.

    python examples/dataset_and_dataloader.py --out out/example_dataset            # configs/default.toml, 1 frame per map
    python examples/dataset_and_dataloader.py --out out/example_dataset --tiny     # the wall scene, 2 frames, 64x36

The full run renders the five procedural maps in the cpu preset's 160x160 window (minutes); the
tiny one writes its own config: scenes/wall.xml at a random distance per frame. Then every sample
carries the image, depth and, on request, normals, semantics, K and the same frame under HB.
"""
import argparse
from pathlib import Path

from torch.utils.data import DataLoader

from ledsim.dataset import generate, load_config
from led_depth.data import DepthDataset, index_frames
from led_depth.protocol import Protocol

REPO = Path(__file__).resolve().parents[1]
TINY_CONFIG = f"""\
name = "example-tiny"
frames_per_map = 2
width = 64
height = 36
spp = 2

[illuminations]
HB = "hb"
Pattern = "checker0.5"

[[maps]]
name = "wall"
split = "train"
scene = "{REPO / 'scenes' / 'wall.xml'}"
[maps.vary]
distance = [5.0, 40.0]
"""


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", required=True, type=Path)
    ap.add_argument("--tiny", action="store_true", help="the wall scene, 2 frames of 64x36")
    args = ap.parse_args()
    args.out.mkdir(parents=True, exist_ok=True)
    if args.tiny:
        config = args.out / "tiny.toml"
        config.write_text(TINY_CONFIG)
        cfg = load_config(config)
    else:
        cfg = load_config(REPO / "configs" / "default.toml", overrides={"frames_per_map": 1})
    root = args.out / "dataset"
    summary = generate(cfg, root, workers=1, progress=False, log=lambda message: None)   # resumes if rerun
    print(summary.text())

    split = "train"
    frames = index_frames(root, "Pattern", split)
    # the tiny frames are used as they are; the default config's are already the cpu preset's window
    ds = DepthDataset(frames, Protocol(crop=None, size=None), extra=("normals", "semantics", "K"), pair_with="HB")
    loader = DataLoader(ds, batch_size=2, shuffle=True, num_workers=0)
    batch = next(iter(loader))
    for key, value in batch.items():
        print(f"{key:<10} {tuple(value.shape)} {value.dtype}")
    depth = batch["depth"][batch["valid"]]
    print(f"{len(ds)} {split} frames; depth in the batch {float(depth.min()):.2f}-{float(depth.max()):.2f} m; "
          f"fx of the first sample {float(batch['K'][0, 0, 0]):.2f} px")


if __name__ == "__main__":
    main()

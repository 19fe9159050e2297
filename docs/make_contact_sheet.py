#!/usr/bin/env python3
"""Contact sheet of generated night scenes: one row per map, HD pattern (left) and high beam (right).

    .venv/bin/python docs/make_contact_sheet.py [--seed 0] [--width 480 --height 270 --spp 16]

Each frame is generated with ``ledsim scene generate`` semantics, rendered with
``ledsim render --pattern checker0.5 --pattern hb`` and the two ``ldr_color.png`` are tiled
into docs/figures/scenes_contact_sheet.png (labels: map, split, frame, ambient lux).
"""
from __future__ import annotations

import argparse
import os
import subprocess
import sys
import tempfile
from pathlib import Path

import numpy as np
from PIL import Image, ImageDraw

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))
os.environ.setdefault("DRJIT_LIBLLVM_PATH", "/usr/lib/x86_64-linux-gnu/libLLVM-19.so")

from ledsim.scenes import MAP_NAMES, split_of  # noqa: E402
from ledsim.scenes.export import write_frame  # noqa: E402
from ledsim.scenes.frame import generate_frame  # noqa: E402

# frames chosen to show each map's character (any index works)
DEFAULT_INDEX = {"urban_grid": 2, "suburban": 1, "rural": 3, "highway": 4, "old_town": 0}


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--width", type=int, default=480)
    ap.add_argument("--height", type=int, default=270)
    ap.add_argument("--spp", type=int, default=16)
    ap.add_argument("--out", default=str(REPO / "docs" / "figures" / "scenes_contact_sheet.png"))
    ap.add_argument("--maps", nargs="*", default=MAP_NAMES)
    args = ap.parse_args(argv)
    tiles = []
    with tempfile.TemporaryDirectory() as tmp:
        for name in args.maps:
            index = DEFAULT_INDEX.get(name, 0)
            frame = generate_frame(name, args.seed, index)
            xml = write_frame(frame, Path(tmp) / name)
            rdir = Path(tmp) / f"{name}_render"
            subprocess.run([sys.executable, "-m", "ledsim", "render", str(xml), "--pattern", "checker0.5",
                            "--pattern", "hb", "--width", str(args.width), "--height", str(args.height),
                            "--spp", str(args.spp), "--no-preview", "--quiet", "--out", str(rdir)],
                           check=True, cwd=REPO)
            row = []
            for ill in ("checker0.5", "hb"):
                im = Image.open(rdir / ill / "ldr_color.png").convert("RGB")
                d = ImageDraw.Draw(im)
                d.text((6, 4), f"{name} ({split_of(name)}) seed {args.seed} frame {index}  "
                               f"{frame.ambient_lux:.1f} lx  {ill}", fill=(255, 255, 0))
                row.append(np.asarray(im))
            tiles.append(np.concatenate(row, axis=1))
            print(f"{name}: {len(frame.objects)} objects, {len(frame.projectors)} lamps, {frame.ambient_lux:.2f} lx")
    sheet = np.concatenate(tiles, axis=0)
    Path(args.out).parent.mkdir(parents=True, exist_ok=True)
    Image.fromarray(sheet).save(args.out, optimize=True)
    print(args.out)


if __name__ == "__main__":
    main()

"""A pattern of your own: a matrix made in numpy, saved as an image, projected by the HD module.

    python examples/custom_pattern.py --out out/example_custom            # 160x160 window, 16 spp
    python examples/custom_pattern.py --out out/example_custom --tiny     # 96x96 window, 4 spp

The matrix has the module's shape (rows x columns, row 0 at the top, column 0 at the left, seen
from behind the lamp): here vertical bars whose width grows from 1 to 8 module pixels. It is saved
as an 8-bit PNG (0 = off, 255 = on; the ``image:`` pattern reads grey levels as sRGB, so only the
two ends are exact intensity fractions) and rendered on the wall 15 m ahead with
``illuminations=["image:OUT/pattern.png"]`` (``ledsim render -p image:OUT/pattern.png`` does the same).
Writes OUT/pattern.png, OUT/render/ and prints the luminance where the module's pixel is on vs off.
"""
import argparse
from pathlib import Path

import numpy as np
from PIL import Image

import ledsim
from ledsim.headlight import module_preset

REPO = Path(__file__).resolve().parents[1]


def bars(rows: int, cols: int) -> np.ndarray:
    """On / off vertical bars, 1, 2, ... 8 module pixels wide, alternating across the matrix."""
    on, col, width = [], 0, 1
    while col < cols:
        on += [True] * width + [False] * width
        col += 2 * width
        width = width % 8 + 1
    return np.broadcast_to(np.array(on[:cols]), (rows, cols))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", required=True, type=Path)
    ap.add_argument("--tiny", action="store_true", help="a 96x96 window at 4 spp")
    args = ap.parse_args()
    module = module_preset("nsdd")
    matrix = bars(module.rows, module.cols)
    args.out.mkdir(parents=True, exist_ok=True)
    png = args.out / "pattern.png"
    Image.fromarray(np.where(matrix, 255, 0).astype(np.uint8)).save(png)
    size = dict(window="240:96", spp=4) if args.tiny else dict(window="320:160", spp=16)
    spec = f"image:{png}"
    r = ledsim.render_scene(REPO / "scenes" / "wall.xml", [spec], params={"distance": 15}, ambient_lux=0.0, **size)
    r.write(args.out / "render", overwrite=True)
    # which module pixel lights each camera pixel: on-pixels should be far brighter than off-pixels
    lit, on = r.headlight_visible, r.lit_by(matrix)
    lum = r.luminance(spec)
    print(f"{module.cols}x{module.rows} matrix, {int(matrix.sum())} pixels on; wall luminance where the "
          f"module pixel is on {lum[on].mean():.3g} cd/m^2, off {lum[lit & ~on].mean():.3g} cd/m^2")


if __name__ == "__main__":
    main()

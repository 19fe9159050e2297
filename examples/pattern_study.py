"""A few HD-module patterns on one scene: ROI luminance and contrast per pattern, as a table.

    python examples/pattern_study.py --out out/example_patterns            # 160x160 window, 16 spp
    python examples/pattern_study.py --out out/example_patterns --tiny     # 96x96 window, 4 spp

Only a centred window of the 1920x1080 frame is rendered (0.125 / 0.16 deg per pixel), fine
enough to resolve 0.5 deg cells; a whole 128x72 frame (0.94 deg per pixel) would blur them away.

The scene is the white wall 15 m ahead (scenes/wall.xml). The ROI is the wall's pixels the HD
module reaches (ground truth ``headlight_visible``). Each pixel's module pixel (``headlight_uv``)
says whether the pattern switches it on; the contrast is (L_on - L_off) / (L_on + L_off) of the
mean luminances of the two sets (lens blur and the neighbouring cells' light keep it below 1).
Writes OUT/patterns.csv.
"""
import argparse
import csv
from pathlib import Path

import numpy as np

import ledsim
from ledsim.headlight import parse_illumination, pattern_matrix

REPO = Path(__file__).resolve().parents[1]
PATTERNS = ["checker0.5", "checker1.0", "hlines0.5", "full", "hb"]


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", required=True, type=Path)
    ap.add_argument("--tiny", action="store_true", help="a 96x96 window at 4 spp")
    ap.add_argument("--distance", type=float, default=15.0, help="wall distance, m (default 15)")
    args = ap.parse_args()
    size = dict(window="240:96", spp=4) if args.tiny else dict(window="320:160", spp=16)
    r = ledsim.render_scene(REPO / "scenes" / "wall.xml", PATTERNS, params={"distance": args.distance},
                            ambient_lux=0.0, **size)
    roi = r.headlight_visible
    rows = []
    for spec in PATTERNS:
        lum = r.luminance(spec)
        pattern = parse_illumination(spec).pattern
        on = roi if pattern is None else r.lit_by(pattern_matrix(pattern, r.record.module))
        off = roi & ~on
        l_on, l_off = float(lum[on].mean()), float(lum[off].mean()) if off.any() else float("nan")
        rows.append({"illumination": spec, "roi_mean_cd_m2": float(lum[roi].mean()), "on_cd_m2": l_on,
                     "off_cd_m2": l_off, "contrast": (l_on - l_off) / (l_on + l_off)})
    args.out.mkdir(parents=True, exist_ok=True)
    with open(args.out / "patterns.csv", "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=list(rows[0]))
        w.writeheader()
        w.writerows(rows)
    print(f"wall at {args.distance:g} m, ROI {int(roi.sum())} px")
    print(f"{'illumination':<12} {'ROI cd/m2':>10} {'on':>8} {'off':>8} {'contrast':>8}")
    for row in rows:
        print(f"{row['illumination']:<12} {row['roi_mean_cd_m2']:>10.4g} {row['on_cd_m2']:>8.3g} "
              f"{row['off_cd_m2']:>8.3g} {row['contrast']:>8.3f}")


if __name__ == "__main__":
    main()

"""Render the demo street under the HD checker pattern and the high beams, plot luminance and depth.

    python examples/render_and_plot.py --out out/example_plot            # 480x270, 16 spp
    python examples/render_and_plot.py --out out/example_plot --tiny     # 64x36, 2 spp (seconds)

Writes OUT/plot.png (log luminance in cd/m^2 of both illuminations, z-depth in metres) and
OUT/render/ (the files `ledsim render` writes, from the same Render object).
"""
import argparse
from pathlib import Path

import matplotlib

matplotlib.use("Agg")   # files only, no display
import matplotlib.pyplot as plt
import numpy as np

import ledsim

REPO = Path(__file__).resolve().parents[1]


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", required=True, type=Path)
    ap.add_argument("--tiny", action="store_true", help="64x36 at 2 spp")
    args = ap.parse_args()
    size = dict(width=64, height=36, spp=2) if args.tiny else dict(width=480, height=270, spp=16)
    r = ledsim.render_scene(REPO / "scenes" / "demo_street.xml", ["checker0.5", "hb"], **size)
    fig, axes = plt.subplots(1, 3, figsize=(15, 3.2))
    for ax, spec in zip(axes, ("checker0.5", "hb")):
        im = ax.imshow(np.log10(np.maximum(r.luminance(spec), 1e-3)), cmap="magma", vmin=-3, vmax=1)
        ax.set_title(f"{spec}: log10 luminance (cd/m$^2$)")
        fig.colorbar(im, ax=ax)
    im = axes[2].imshow(np.minimum(r.depth, 100.0), cmap="turbo_r")
    axes[2].set_title("z-depth (m, sky = 100)")
    fig.colorbar(im, ax=axes[2])
    for ax in axes:
        ax.axis("off")
    args.out.mkdir(parents=True, exist_ok=True)
    fig.savefig(args.out / "plot.png", dpi=80, bbox_inches="tight")
    r.write(args.out / "render", overwrite=True)
    road = np.isfinite(r.depth)
    print(f"mean luminance checker0.5 {r.luminance('checker0.5')[road].mean():.4g} cd/m^2, "
          f"hb {r.luminance('hb')[road].mean():.4g} cd/m^2; nearest surface {r.depth.min():.2f} m")


if __name__ == "__main__":
    main()

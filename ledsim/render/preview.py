"""Figures a person reads: a render's ``preview.png`` and a dataset's contact sheet.

Every panel is titled; the 8-bit images get a luminance colour bar in cd/m^2 (their white point
through the sRGB curve) and the z-depth a colour bar in metres (turbo, log scale). The preview
draws the paper's evaluation ROI (:data:`PAPER_ROI`: mask[165:210, 20:270] of the 320x320
output, the centred 640-pixel square of the 1080-pixel-high frame; led_depth/masks.py evaluates on
it) on every panel.
"""
from __future__ import annotations

import io

import numpy as np
from PIL import Image

from ..io import atomic_write_bytes
from .outputs import srgb_encode

DEPTH_RANGE_M = (0.5, 100.0)
DEPTH_CMAP = "turbo_r"
PAPER_ROI = (165, 210, 20, 270)   # y0, y1, x0, x1 of the paper's ROI in its 320 x 320 network input
PAPER_ROI_REF = (320, 320)
# the ROI as fractions of the centred crop square (y0, y1, x0, x1), and that square's side as a
# fraction of the frame height
ROI_IN_CROP = tuple(v / PAPER_ROI_REF[i // 2] for i, v in enumerate(PAPER_ROI))
CROP_OF_HEIGHT = 640 / 1080
PANEL_WIDTH_PX, MIN_PANEL_WIDTH_PX = 640, 360
LAMP_NAMES = {"hb": "high beams", "lb": "low beams", "full": "HD module, all on"}


def depth_norm():
    from matplotlib.colors import LogNorm   # heavy: loaded only to draw a figure

    return LogNorm(*DEPTH_RANGE_M, clip=True)


def depth_rgb(depth: np.ndarray) -> np.ndarray:
    """(H, W) z-depth in metres -> (H, W, 3) uint8: turbo on a log scale, sky (inf) black."""
    from matplotlib import colormaps   # heavy: loaded only to draw a figure

    d = np.nan_to_num(depth, nan=DEPTH_RANGE_M[1], posinf=DEPTH_RANGE_M[1])
    rgb = colormaps[DEPTH_CMAP](np.asarray(depth_norm()(d)), bytes=True)[..., :3]
    rgb[~np.isfinite(depth)] = 0
    return rgb


def illumination_title(name: str) -> str:
    """'checker0.5+lb' -> 'HD pattern checker0.5 + low beams'."""
    parts = [LAMP_NAMES.get(p, f"HD pattern {p}") for p in name.split("+")]
    return " + ".join(parts)


def roi_rectangle(h: int, w: int, windowed: bool):
    """matplotlib Rectangle of the ROI in an h x w panel: ``windowed`` panels are the crop itself."""
    from matplotlib.patches import Rectangle   # heavy: loaded only to draw a figure

    y0, y1, x0, x1 = ROI_IN_CROP
    if windowed:
        top, left, side_y, side_x = 0.0, 0.0, h, w
    else:
        side_y = side_x = CROP_OF_HEIGHT * h
        top, left = (h - side_y) / 2, (w - side_x) / 2
    return Rectangle((left + x0 * side_x, top + y0 * side_y), (x1 - x0) * side_x, (y1 - y0) * side_y,
                     fill=False, edgecolor="white", linestyle="--", linewidth=1.0)


def shrink(image: np.ndarray, width: int) -> np.ndarray:
    h, w = image.shape[:2]
    if w <= width:
        return image
    size = (width, max(int(round(h * width / w)), 1))
    return np.asarray(Image.fromarray(image).resize(size, Image.Resampling.BOX))


def luminance_colorbar(fig, ax, white_cd_m2: float) -> None:
    """A grey ramp under ``ax``: what each 8-bit grey level means in cd/m^2."""
    from matplotlib.cm import ScalarMappable   # heavy: loaded only to draw a figure
    from matplotlib.colors import ListedColormap, Normalize   # heavy: loaded only to draw a figure

    grey = srgb_encode(np.linspace(0.0, 1.0, 256))
    cmap = ListedColormap(np.stack([grey] * 3, -1))
    bar = fig.colorbar(ScalarMappable(Normalize(0.0, white_cd_m2), cmap), ax=ax, orientation="horizontal",
                       fraction=0.05, pad=0.03)
    bar.set_label("luminance [cd/m$^2$] (white and above: %.3g)" % white_cd_m2)


def depth_colorbar(fig, ax=None, cax=None) -> None:
    """The depth colour bar under ``ax`` (space taken from it), or drawn in ``cax``."""
    from matplotlib import colormaps   # heavy: loaded only to draw a figure
    from matplotlib.cm import ScalarMappable   # heavy: loaded only to draw a figure

    bar = fig.colorbar(ScalarMappable(depth_norm(), colormaps[DEPTH_CMAP]), ax=None if cax else ax, cax=cax,
                       orientation="horizontal", **({} if cax else {"fraction": 0.05, "pad": 0.03}))
    bar.set_label("z-depth [m] (sky: black)")


def write_preview(path, ldr_images: dict[str, np.ndarray], depth: np.ndarray, whites_cd_m2: dict[str, float],
                  windowed: bool = False) -> None:
    """One row: every illumination's 8-bit image (titled, a luminance bar to its white point in
    ``whites_cd_m2``), then the z-depth (depth bar), the ROI dashed on each; written as a PNG."""
    import matplotlib   # heavy: loaded only to draw a figure

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt   # after the Agg backend is chosen

    tiles = [(illumination_title(n), shrink(img[..., :3], PANEL_WIDTH_PX), whites_cd_m2[n])
             for n, img in ldr_images.items()]
    tiles.append(("z-depth [m]", shrink(depth_rgb(depth), PANEL_WIDTH_PX), None))
    h, w = tiles[-1][1].shape[:2]
    inches = max(w, MIN_PANEL_WIDTH_PX) / 100   # small renders drawn larger: the labels stay readable
    fig, axes = plt.subplots(1, len(tiles), figsize=(len(tiles) * inches, inches * h / w + 1.3), dpi=100,
                             squeeze=False)
    for ax, (title, tile, white) in zip(axes[0], tiles):
        ax.imshow(tile, interpolation="nearest")
        ax.add_patch(roi_rectangle(*tile.shape[:2], windowed))
        ax.set_title(title, fontsize=10)
        ax.set_axis_off()
        (depth_colorbar(fig, ax) if white is None else luminance_colorbar(fig, ax, white))
    atomic_write_bytes(path, png_bytes(fig))
    plt.close(fig)


def png_bytes(fig) -> bytes:
    buf = io.BytesIO()
    fig.savefig(buf, format="png", bbox_inches="tight", pad_inches=0.05)
    return buf.getvalue()

"""Figures a person reads: a render's ``preview.png`` and a dataset's contact sheet.

Every panel is titled; the 8-bit images get a luminance colour bar in cd/m^2 (their white point
through the sRGB curve) and the z-depth a colour bar in metres (turbo, log scale). The preview
draws the paper's evaluation ROI (:data:`PAPER_ROI`: mask[165:210, 20:270] of the 320x320
output, the centred 640-pixel square of the 1080-pixel-high frame; led_depth/masks.py evaluates on
it) on every panel, and a second row shows that ROI at full resolution, magnified: the checker's cells
on the road are a few pixels each and vanish when a frame is shrunk to a panel.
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


def roi_box(h: int, w: int, windowed: bool) -> tuple[float, float, float, float]:
    """The ROI in an h x w image, in pixels (y0, y1, x0, x1): ``windowed`` images are the crop itself."""
    y0, y1, x0, x1 = ROI_IN_CROP
    if windowed:
        top, left, side_y, side_x = 0.0, 0.0, h, w
    else:
        side_y = side_x = CROP_OF_HEIGHT * h
        top, left = (h - side_y) / 2, (w - side_x) / 2
    return top + y0 * side_y, top + y1 * side_y, left + x0 * side_x, left + x1 * side_x


def roi_rectangle(h: int, w: int, windowed: bool):
    """matplotlib Rectangle of the ROI in an h x w panel (:func:`roi_box`)."""
    from matplotlib.patches import Rectangle   # heavy: loaded only to draw a figure

    y0, y1, x0, x1 = roi_box(h, w, windowed)
    return Rectangle((x0, y0), x1 - x0, y1 - y0, fill=False, edgecolor="white", linestyle="--", linewidth=1.0)


def roi_crop(image: np.ndarray, windowed: bool) -> np.ndarray:
    """The ROI of a full-resolution image, whole pixels (at least one each way)."""
    y0, y1, x0, x1 = roi_box(*image.shape[:2], windowed)
    top, left = int(np.floor(y0)), int(np.floor(x0))
    return image[top:max(int(np.ceil(y1)), top + 1), left:max(int(np.ceil(x1)), left + 1)]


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
    """Two rows, written as a PNG. Above: every illumination's 8-bit image (titled, a luminance bar
    to its white point in ``whites_cd_m2``), then the z-depth (depth bar), the ROI dashed on each.
    Below: the same panels' ROI cut from the full-resolution images, magnified (nearest pixel)."""
    import matplotlib   # heavy: loaded only to draw a figure

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt   # after the Agg backend is chosen

    full = [(illumination_title(n), img[..., :3], whites_cd_m2[n]) for n, img in ldr_images.items()]
    full.append(("z-depth [m]", depth_rgb(depth), None))
    tiles = [(title, shrink(img, PANEL_WIDTH_PX), white) for title, img, white in full]
    rois = [roi_crop(img, windowed) for _, img, _ in full]
    h, w = tiles[-1][1].shape[:2]
    roi_h, roi_w = rois[-1].shape[:2]
    inches = max(w, MIN_PANEL_WIDTH_PX) / 100   # small renders drawn larger: the labels stay readable
    top_in, roi_in = inches * h / w + 1.3, inches * roi_h / roi_w + 0.6
    fig, axes = plt.subplots(2, len(tiles), figsize=(len(tiles) * inches, top_in + roi_in), dpi=100, squeeze=False,
                             gridspec_kw={"height_ratios": [top_in, roi_in], "hspace": 0.25})
    for ax, roi_ax, (title, tile, white), roi in zip(axes[0], axes[1], tiles, rois):
        ax.imshow(tile, interpolation="nearest")
        ax.add_patch(roi_rectangle(*tile.shape[:2], windowed))
        ax.set_title(title, fontsize=10)
        ax.set_axis_off()
        (depth_colorbar(fig, ax) if white is None else luminance_colorbar(fig, ax, white))
        roi_ax.imshow(roi, interpolation="nearest")
        roi_ax.set_title(f"ROI, full resolution ({roi.shape[1]} x {roi.shape[0]} px)", fontsize=9)
        roi_ax.set_axis_off()
    atomic_write_bytes(path, png_bytes(fig))
    plt.close(fig)


def png_bytes(fig) -> bytes:
    buf = io.BytesIO()
    fig.savefig(buf, format="png", bbox_inches="tight", pad_inches=0.05)
    return buf.getvalue()

"""Evaluation / training masks: the paper's ROI, outside-ROI, full image, headlight-lit pixels, the
ROI split by the HD module's light (``roi_lit``: ROI pixels the module lights; ``roi_unlit``: the rest),
and other road users' pixels (``road_users``; ``roi_road_users``: those inside the ROI), the pixels
anti-glare masking darkens (evaluation only).

Road users are the semantic classes the anti-glare mask switches the module off for
(:data:`ledsim.headlight.antiglare.ROAD_USER_CLASSES`: car, truck, bus, motorcycle, bicycle, person,
rider), read from the dataset's ``semantic_segmentation/<frame>.png`` (ids of
:data:`ledsim.semantics.CLASSES`).

The ROI is ``mask[165:210, 20:270]`` in the 320x320 protocol output (full frame x 680-1180,
y 550-640). At other output sizes it scales proportionally (same crop, other resolution), or
pass an explicit box in output pixels.
"""
from __future__ import annotations

import numpy as np
import torch

from ledsim.headlight.antiglare import ROAD_USER_CLASSES
from ledsim.render.preview import PAPER_ROI, PAPER_ROI_REF   # the one statement of the paper's ROI
from ledsim.semantics import CLASS_IDS

from .errors import LedDepthError

MASKS = ("roi", "oroi", "full", "lit", "roi_lit", "roi_unlit", "road_users", "roi_road_users")
LIT_MASKS = ("lit", "roi_lit", "roi_unlit")   # need headlight_uv in the dataset
ROAD_USER_MASKS = ("road_users", "roi_road_users")   # need semantic_segmentation; evaluation only
ROAD_USER_IDS = tuple(CLASS_IDS[c] for c in ROAD_USER_CLASSES)


def road_user_pixels(semantic: np.ndarray) -> np.ndarray:
    """HxW semantic ids -> HxW bool: pixels of other road users (vehicles, pedestrians, cyclists)."""
    return np.isin(np.asarray(semantic), ROAD_USER_IDS)


def roi_box(h: int, w: int, box=None) -> tuple[int, int, int, int]:
    """(y0, y1, x0, x1) of the ROI in an h x w output; the paper's box scaled unless ``box`` given."""
    if box is not None:
        return tuple(int(v) for v in box)
    y0, y1, x0, x1 = PAPER_ROI
    ry, rx = h / PAPER_ROI_REF[0], w / PAPER_ROI_REF[1]
    return int(round(y0 * ry)), int(round(y1 * ry)), int(round(x0 * rx)), int(round(x1 * rx))


def roi_mask(h: int, w: int, box=None) -> torch.Tensor:
    y0, y1, x0, x1 = roi_box(h, w, box)
    m = torch.zeros(h, w, dtype=torch.bool)
    m[y0:y1, x0:x1] = True
    return m


def region_mask(kind: str, shape, *, lit: torch.Tensor | None = None, road_users: torch.Tensor | None = None,
                box=None) -> torch.Tensor:
    """A bool mask of ``shape`` (..., h, w) for one region kind."""
    h, w = shape[-2], shape[-1]
    if kind == "full":
        return torch.ones(shape, dtype=torch.bool)
    if kind == "roi":
        return roi_mask(h, w, box).expand(shape)
    if kind == "oroi":
        return (~roi_mask(h, w, box)).expand(shape)
    if kind in LIT_MASKS:
        if lit is None:
            raise LedDepthError(f"mask {kind!r} needs headlight_uv/<frame>.exr (channel 'visible') in the dataset")
        lit_px = lit.bool().expand(shape)
        if kind == "lit":
            return lit_px
        roi = roi_mask(h, w, box).expand(shape)
        return roi & lit_px if kind == "roi_lit" else roi & ~lit_px
    if kind in ROAD_USER_MASKS:
        if road_users is None:
            raise LedDepthError(f"mask {kind!r} needs semantic_segmentation/<frame>.png in the dataset")
        users = road_users.bool().expand(shape)
        return users if kind == "road_users" else users & roi_mask(h, w, box).expand(shape)
    raise LedDepthError(f"unknown mask {kind!r}; choose from {', '.join(MASKS)}")


def parse_box(text: str | None):
    if not text:
        return None
    try:
        box = tuple(int(v) for v in text.split(","))
    except ValueError:
        box = ()
    if len(box) != 4 or not (box[0] < box[1] and box[2] < box[3]):
        raise LedDepthError(f"ROI box must be 'y0,y1,x0,x1' with y0<y1, x0<x1, not {text!r}")
    return box

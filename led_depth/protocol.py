"""The paper's pre-processing: centre crop 640 -> resize 320, depth capped at 100 m.

Image and depth go through the same geometric transform. Options the official code lacks:
GT depth resized by nearest or min pooling (bilinear blends depth across object edges) and a
validity mask (sky / inf and non-positive depth) that follows the same transform.

Pre-windowed frames (ledsim's dataset ``[window]``: only the centre crop rendered, at the output
size; their camera_params.json has a ``window`` record), or frames already of the output size, get
no second crop (:meth:`Protocol.for_frame`); they are resized only if the output size differs.
"""
from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import numpy as np
import torch
import torch.nn.functional as F

from .errors import LedDepthError

DEPTH_RESIZE = ("bilinear", "nearest", "min")


def _pair(v):
    if v is None:
        return None
    if isinstance(v, int):
        return (v, v)
    h, w = (int(x) for x in v)
    return (h, w)


@dataclass(frozen=True)
class Protocol:
    """crop / size: int (square), (h, w) or None (keep). Defaults are the paper's."""
    crop: int | tuple[int, int] | None = 640
    size: int | tuple[int, int] | None = 320
    max_depth: float = 100.0
    depth_resize: str = "bilinear"   # paper: bilinear, antialiased like torchvision Resize
    sky_mask: bool = False           # paper: sky is 100 m and counted

    def __post_init__(self):
        if self.depth_resize not in DEPTH_RESIZE:
            raise LedDepthError(f"depth resize must be one of {', '.join(DEPTH_RESIZE)}, not {self.depth_resize!r}")
        if self.max_depth <= 0:
            raise LedDepthError(f"max depth must be positive, not {self.max_depth}")
        for name in ("crop", "size"):
            v = _pair(getattr(self, name))
            if v is not None and min(v) <= 0:
                raise LedDepthError(f"{name} must be positive, not {getattr(self, name)}")

    # -- geometry ---------------------------------------------------------------------------
    def is_prewindowed(self, h: int, w: int, window: dict | None = None) -> bool:
        """Whether an h x w frame is already the protocol's crop: it has a ``window`` record, or
        it already is the output size."""
        return window is not None or _pair(self.size) == (h, w)

    def for_frame(self, h: int, w: int, window: dict | None = None) -> "Protocol":
        """The protocol for one h x w frame: itself, or without the crop for pre-windowed frames."""
        return dataclasses.replace(self, crop=None) if self.is_prewindowed(h, w, window) else self

    def crop_box(self, h: int, w: int) -> tuple[int, int, int, int]:
        """(top, left, height, width) of the centre crop, as torchvision CenterCrop rounds it."""
        c = _pair(self.crop)
        if c is None:
            return 0, 0, h, w
        ch, cw = c
        if ch > h or cw > w:
            raise LedDepthError(f"crop {ch}x{cw} is larger than the {h}x{w} frame")
        return int(round((h - ch) / 2.0)), int(round((w - cw) / 2.0)), ch, cw

    def out_size(self, h: int, w: int) -> tuple[int, int]:
        _, _, ch, cw = self.crop_box(h, w)
        s = _pair(self.size)
        return (ch, cw) if s is None else s

    def _crop_hw(self, a: np.ndarray) -> np.ndarray:
        """Crop an (H, W, ...) array."""
        top, left, ch, cw = self.crop_box(a.shape[0], a.shape[1])
        return a[top:top + ch, left:left + cw]

    # -- transforms (all on CHW float tensors) ----------------------------------------------
    def image(self, img: np.ndarray | torch.Tensor) -> torch.Tensor:
        """HxWx3 uint8 (or HxW gray) -> 3xhxw float32 in [0, 1] (ToTensor, crop, antialiased resize)."""
        a = img.numpy() if isinstance(img, torch.Tensor) else np.asarray(img)
        size = self.out_size(*a.shape[:2])
        scale = {np.dtype(np.uint8): 255.0, np.dtype(np.uint16): 65535.0}.get(a.dtype, 1.0)
        a = self._crop_hw(a)  # crop first: 5x fewer pixels to convert at 1920x1080 -> 640
        t = torch.from_numpy(np.array(a))  # a writable, contiguous copy
        if t.ndim == 2:
            t = t[..., None].expand(-1, -1, 3)
        t = t[..., :3].permute(2, 0, 1).float() / scale
        return _resize(t, size, "bilinear")

    def depth(self, depth: np.ndarray) -> tuple[torch.Tensor, torch.Tensor]:
        """HxW metres -> (1xhxw depth capped at max_depth, 1xhxw bool validity).

        Everything past max_depth (inf included) becomes max_depth before resizing, as the
        official loader does. ``valid`` is False for sky / non-finite / non-positive depth when
        ``sky_mask`` is on (a resized pixel is valid only if every source pixel it blends is).
        """
        depth = np.asarray(depth)
        size = self.out_size(*depth.shape[:2])
        d = torch.from_numpy(np.array(self._crop_hw(depth), dtype=np.float32))
        ok = torch.isfinite(d) & (d > 0)
        d = torch.where(torch.isnan(d), torch.full_like(d, self.max_depth), d)
        d = d.clamp(max=self.max_depth).clamp(min=0.0)[None]
        d = _resize(d, size, self.depth_resize)
        if self.sky_mask:
            v = _resize(ok[None].float(), size, self.depth_resize)
            valid = v >= 1.0 - 1e-6
        else:
            valid = torch.ones_like(d, dtype=torch.bool)
        return d, valid

    def binary(self, mask: np.ndarray) -> torch.Tensor:
        """HxW 0/1 (or bool) pixel mask, e.g. headlight visibility -> 1xhxw bool, set where most of the
        output pixel is set."""
        mask = np.asarray(mask)
        size = self.out_size(*mask.shape[:2])
        v = torch.from_numpy(np.nan_to_num(np.array(self._crop_hw(mask), dtype=np.float32)))[None]
        if tuple(v.shape[-2:]) != tuple(size):
            v = F.adaptive_avg_pool2d(v[None], size)[0]
        return v >= 0.5


    def labels(self, ids: np.ndarray) -> torch.Tensor:
        """HxW integer labels (class ids) -> 1xhxw int64, nearest neighbour (ids never blend)."""
        a = np.asarray(ids)
        size = self.out_size(*a.shape[:2])
        t = torch.from_numpy(np.array(self._crop_hw(a), dtype=np.int64))[None]
        if tuple(t.shape[-2:]) == tuple(size):
            return t.contiguous()
        return F.interpolate(t[None].double(), size=size, mode="nearest-exact")[0].long()

    def intrinsics(self, K, h: int, w: int) -> torch.Tensor:
        """The 3x3 intrinsics of an h x w frame's K (pixel i spans [i, i+1], ledsim's ``K``) after the
        crop and the resize: the crop moves the principal point, the resize scales every row but the last."""
        top, left, ch, cw = self.crop_box(h, w)
        oh, ow = self.out_size(h, w)
        k = np.array(K, dtype=np.float64).reshape(3, 3)
        k[0, 2] -= left
        k[1, 2] -= top
        return torch.from_numpy(np.diag([ow / cw, oh / ch, 1.0]) @ k).float()

def _resize(t: torch.Tensor, size: tuple[int, int], mode: str) -> torch.Tensor:
    if tuple(t.shape[-2:]) == tuple(size):
        return t.contiguous()
    x = t[None]
    if mode == "bilinear":
        x = F.interpolate(x, size=size, mode="bilinear", align_corners=False, antialias=True)
    elif mode == "nearest":
        x = F.interpolate(x, size=size, mode="nearest-exact")
    elif mode == "min":
        if x.shape[-2] >= size[0] and x.shape[-1] >= size[1]:
            x = -F.adaptive_max_pool2d(-x, size)
        else:  # upsampling: every output pixel has one source pixel
            x = F.interpolate(x, size=size, mode="nearest-exact")
    else:
        raise LedDepthError(f"unknown resize mode {mode!r}")
    return x[0]

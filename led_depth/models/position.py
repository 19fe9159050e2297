"""Position-aware input: fixed channels appended to the image before the network.

A convolutional network is translation-equivariant: from the image alone it cannot know where in
the frame a pixel is, so it cannot know where a pattern cell *should* fall for a given depth, which
is the structured-light cue (a cell's offset from where it lands on a reference plane). Two kinds
of channel give it that:

- ``xy``: the pixel's coordinates, x and y from -1 at the first pixel to +1 at the last, across the
  network's input (CoordConv). A dataset's frames share one camera and one window, so these are
  the frame's coordinates up to a fixed affine map;
- ``reference``: the pattern's reference image (:mod:`led_depth.reference`, what the camera sees
  of the module's pattern on a plane at a reference distance), as monocular structured-light
  networks take the projected pattern beside the image. It is a buffer of the model, so a
  checkpoint carries it; resized bilinearly when the input's size differs.

The wrapped network is built with ``3 + channels`` input channels; without extra channels no
wrapper is made, so a plain model and its checkpoints stay as they were.
"""
from __future__ import annotations

import torch
import torch.nn as nn
import torch.nn.functional as F

from ..errors import LedDepthError

EXTRA_CHANNELS = {"xy": 2, "reference": 1}


def channel_count(kinds) -> int:
    """Input channels the ``kinds`` add; LedDepthError naming an unknown or repeated kind."""
    if isinstance(kinds, str) or not isinstance(kinds, (list, tuple)):
        raise LedDepthError(f"extra channels must be a list of {', '.join(EXTRA_CHANNELS)}, not {kinds!r}")
    if any(k not in EXTRA_CHANNELS for k in kinds) or len(set(kinds)) != len(kinds):
        raise LedDepthError(f"extra channels must be distinct names of {', '.join(EXTRA_CHANNELS)}, "
                            f"not {list(kinds)!r}")
    return sum(EXTRA_CHANNELS[k] for k in kinds)


def coordinates(b: int, h: int, w: int, device, dtype) -> torch.Tensor:
    """(b, 2, h, w): x then y of each pixel, -1 at the first pixel and +1 at the last."""
    ys = torch.linspace(-1.0, 1.0, h, device=device, dtype=dtype)
    xs = torch.linspace(-1.0, 1.0, w, device=device, dtype=dtype)
    yy, xx = torch.meshgrid(ys, xs, indexing="ij")
    return torch.stack([xx, yy])[None].expand(b, 2, h, w)


class WithExtraChannels(nn.Module):
    """``net(cat(image, extra channels))``, ``net`` built for ``3 + channel_count(kinds)`` inputs;
    ``reference``: the (h, w) reference image in [0, 1] when ``kinds`` holds it."""

    def __init__(self, net: nn.Module, kinds, reference=None):
        super().__init__()
        channel_count(kinds)
        self.net, self.kinds = net, tuple(kinds)
        if "reference" in self.kinds:
            if reference is None:
                raise LedDepthError("extra channel 'reference' needs the pattern's reference image")
            ref = torch.as_tensor(reference, dtype=torch.float32)
            self.register_buffer("reference", ref.reshape(1, 1, *ref.shape[-2:]).clone())

    def forward(self, x):
        b, _, h, w = x.shape
        parts = [x]
        for kind in self.kinds:
            if kind == "xy":
                parts.append(coordinates(b, h, w, x.device, x.dtype))
            else:
                ref = self.reference.to(x.dtype)
                if ref.shape[-2:] != (h, w):
                    ref = F.interpolate(ref, size=(h, w), mode="bilinear", align_corners=False)
                parts.append(ref.expand(b, 1, h, w))
        return self.net(torch.cat(parts, 1))

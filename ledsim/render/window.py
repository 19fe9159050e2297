"""The trainer's window: render only the centred crop of the frame, at the network's resolution.

The paper's protocol centre-crops 640x640 out of a 1920x1080 frame and box-resizes it to 320x320.
Here the full frame is rendered at ``scale = size / crop`` (960x540) with Mitsuba's film crop window
on the centred ``size`` square: the camera (pose, FOV along x) is the full-frame rig's, so the HD
pattern, the lens and the geometry are too, and with the box pixel filter each window pixel
integrates exactly the ``1/scale x 1/scale`` full-frame pixels the resize averages. The offsets
round like torchvision's CenterCrop of the full frame (top = round((H - crop) / 2), same for left)
and must land on whole film pixels.

Coordinates: window pixel (x, y) covers film pixels [x0 + x, x0 + x + 1) x [y0 + y, y0 + y + 1),
i.e. full-frame pixels [left + x / scale, left + (x + 1) / scale) (and the same in y).
"""
from __future__ import annotations

from dataclasses import dataclass
from fractions import Fraction

import numpy as np

from ..errors import LedsimError


def _pair(value, what: str) -> tuple[int, int]:
    """``n`` or ``[h, w]`` -> (h, w) of positive whole numbers."""
    items = [value, value] if not isinstance(value, (list, tuple)) else list(value)
    if len(items) != 2 or any(isinstance(v, bool) or not isinstance(v, int) or v < 1 for v in items):
        raise LedsimError(f"window {what} must be a positive whole number or [height, width], got {value!r}")
    return int(items[0]), int(items[1])


def _plain(pair: tuple[int, int]):
    return pair[0] if pair[0] == pair[1] else list(pair)


def _text(pair: tuple[int, int]) -> str:
    return str(pair[0]) if pair[0] == pair[1] else f"{pair[0]}x{pair[1]}"


@dataclass(frozen=True)
class Window:
    crop: tuple[int, int]        # (h, w) of the centred crop, pixels of the full frame
    size: tuple[int, int]        # (h, w) of the rendered window
    frame_width: int             # the full frame the crop is taken from
    frame_height: int

    @classmethod
    def make(cls, crop, size, width: int, height: int) -> "Window":
        """A checked window; every problem is one LedsimError naming a valid choice."""
        c, s = _pair(crop, "crop"), _pair(size, "size")
        if c[0] > height or c[1] > width:
            raise LedsimError(f"window crop {_text(c)} is larger than the {width}x{height} frame")
        if Fraction(s[0], c[0]) != Fraction(s[1], c[1]):
            raise LedsimError(f"window size {_text(s)} is not crop {_text(c)} scaled by one factor "
                              f"(pixels must stay square)")
        w = cls(c, s, int(width), int(height))
        if not w._whole():
            raise LedsimError(
                f"window crop {_text(c)} -> size {_text(s)} of the {width}x{height} frame puts the film "
                f"({float(width * w.scale):g}x{float(height * w.scale):g}) or its crop offset "
                f"({float(w.crop_offset[0] * w.scale):g}, {float(w.crop_offset[1] * w.scale):g}) between "
                f"pixels; size {_text(w._nearest_valid())} works")
        return w

    @staticmethod
    def parse(text: str) -> tuple:
        """'640:320' or '640x480:320x240' (height x width) -> (crop, size) for :meth:`make`."""
        parts = str(text).split(":")
        try:
            if len(parts) != 2:
                raise ValueError
            out = []
            for p in parts:
                hw = [int(v) for v in p.lower().split("x")]
                if len(hw) not in (1, 2):
                    raise ValueError
                out.append(hw[0] if len(hw) == 1 else hw)
            return tuple(out)
        except ValueError:
            raise LedsimError(f"--window must be CROP:SIZE (e.g. 640:320, or HxW:HxW), got {text!r}") from None

    # -- geometry ----------------------------------------------------------------------------
    @property
    def scale(self) -> Fraction:
        return Fraction(self.size[1], self.crop[1])

    @property
    def crop_offset(self) -> tuple[int, int]:
        """(left, top) of the crop in full-frame pixels, rounded as torchvision's CenterCrop."""
        return (int(round((self.frame_width - self.crop[1]) / 2.0)),
                int(round((self.frame_height - self.crop[0]) / 2.0)))

    @property
    def crop_box(self) -> tuple[int, int, int, int]:
        """(left, top, right, bottom) of the crop in full-frame pixels (what culling keeps in view)."""
        (ch, cw), (left, top) = self.crop, self.crop_offset
        return left, top, left + cw, top + ch

    def _whole(self, scale: Fraction | None = None) -> bool:
        s = self.scale if scale is None else scale
        left, top = self.crop_offset
        return all((v * s).denominator == 1 for v in (self.frame_width, self.frame_height, left, top))

    def _nearest_valid(self) -> tuple[int, int]:
        """The valid size closest to the requested one (size = crop, scale 1, always is)."""
        ch, cw = self.crop
        ok = [(sw * ch // cw, sw) for sw in range(1, cw + 1)
              if (sw * ch) % cw == 0 and self._whole(Fraction(sw, cw))]
        return min(ok, key=lambda s: (abs(s[1] - self.size[1]), -s[1]))

    @property
    def film(self) -> tuple[int, int]:
        """(width, height) of the scaled full-frame film."""
        return int(self.frame_width * self.scale), int(self.frame_height * self.scale)

    @property
    def offset(self) -> tuple[int, int]:
        """(x0, y0) of the window in film pixels."""
        return tuple(int(v * self.scale) for v in self.crop_offset)

    @property
    def width(self) -> int:
        return self.size[1]

    @property
    def height(self) -> int:
        return self.size[0]

    def film_dict(self) -> dict:
        """hdrfilm size + crop window entries."""
        (fw, fh), (x0, y0) = self.film, self.offset
        return {"width": fw, "height": fh, "crop_offset_x": x0, "crop_offset_y": y0,
                "crop_width": self.width, "crop_height": self.height}

    def intrinsics(self, full_K: np.ndarray) -> np.ndarray:
        """The window's K from the full frame's: focal and principal point scaled, then shifted by the offset."""
        s = float(self.scale)
        K = np.asarray(full_K, float) * np.array([[s], [s], [1.0]])
        K[0, 2] -= self.offset[0]
        K[1, 2] -= self.offset[1]
        return K

    def camera_entry(self, full_K: np.ndarray) -> dict:
        """camera_params.json's ``window`` entry."""
        return {"crop": _plain(self.crop), "size": _plain(self.size), "film": list(self.film),
                "offset": list(self.offset), "frame": [self.frame_width, self.frame_height],
                "crop_offset_frame": list(self.crop_offset), "K_frame": np.asarray(full_K, float).tolist()}

    def to_json(self) -> dict:
        return {"crop": list(self.crop), "size": list(self.size)}

"""OpenEXR (float32) and PNG (8/16-bit) images, written atomically.

EXR channels are named explicitly: one-channel images use ``Y`` (the NSDD /
Replicator convention the official LED loader reads), colour images ``R, G, B``.
"""
from __future__ import annotations

import errno
import os

import numpy as np
import OpenEXR
from PIL import Image

from ..errors import LedsimError
from .atomic import atomic_path


def write_exr(path: str | os.PathLike, channels: dict[str, np.ndarray] | np.ndarray,
              *, compression=OpenEXR.ZIP_COMPRESSION) -> None:
    """Write float32 channels. An (H, W) array becomes channel ``Y``, (H, W, 3) becomes R, G, B."""
    if isinstance(channels, np.ndarray):
        arr = channels
        if arr.ndim == 2:
            channels = {"Y": arr}
        elif arr.ndim == 3 and arr.shape[2] == 3:
            channels = {"R": arr[..., 0], "G": arr[..., 1], "B": arr[..., 2]}
        else:
            raise ValueError(f"write_exr: unsupported array shape {arr.shape}")
    chans = {name: np.ascontiguousarray(a, dtype=np.float32) for name, a in channels.items()}
    header = {"compression": compression, "type": OpenEXR.scanlineimage}
    with atomic_path(path) as tmp:
        try:
            with OpenEXR.File(header, chans) as f:
                f.write(str(tmp))
        except RuntimeError as exc:
            raise _exr_os_error(exc, tmp) from None


# OpenEXR reports a failed write as RuntimeError with the C library's strerror text in it; these
# are the conditions a caller must tell apart (a full disk stops a dataset run).
_EXR_ERRNOS = (errno.ENOSPC, errno.EDQUOT, errno.EROFS, errno.EACCES, errno.EIO)


def _exr_os_error(exc: RuntimeError, path) -> OSError:
    """The OSError an OpenEXR write failure stands for (EIO when its text names no cause)."""
    text = str(exc).strip().splitlines()[0] if str(exc).strip() else type(exc).__name__
    code = next((c for c in _EXR_ERRNOS if os.strerror(c) in text), errno.EIO)
    return OSError(code, f"{os.strerror(code)} (OpenEXR: {text})", str(path))


def read_exr(path: str | os.PathLike) -> dict[str, np.ndarray]:
    """Read every channel of an EXR into float32 arrays keyed by channel name."""
    try:
        with OpenEXR.File(str(path), separate_channels=True) as f:
            return {name: np.asarray(ch.pixels, dtype=np.float32) for name, ch in f.channels().items()}
    except Exception as exc:  # OpenEXR raises plain exceptions with long texts
        raise LedsimError(f"cannot read OpenEXR image ({str(exc).splitlines()[0] if str(exc) else type(exc).__name__})",
                          source=str(path)) from None


def exr_size(path: str | os.PathLike) -> tuple[int, int]:
    """(width, height) of an EXR from its header alone (no pixel is read)."""
    try:
        with OpenEXR.File(str(path), header_only=True) as f:
            (x0, y0), (x1, y1) = f.header()["dataWindow"]
    except Exception as exc:  # as read_exr
        raise LedsimError(f"cannot read OpenEXR image ({str(exc).splitlines()[0] if str(exc) else type(exc).__name__})",
                          source=str(path)) from None
    return int(x1 - x0 + 1), int(y1 - y0 + 1)


def write_png(path: str | os.PathLike, image: np.ndarray, *, palette=None) -> None:
    """Write uint8 (gray or RGB) or uint16 (gray) PNG, deterministically. ``palette``: RGB colours
    of the values of a uint8 gray image, written as a palette PNG (the pixel values stay as they
    are: ``read_png`` gives them back; viewers show the colours)."""
    image = np.ascontiguousarray(image)
    if palette is not None:
        if image.dtype != np.uint8 or image.ndim != 2:
            raise ValueError(f"write_png: a palette needs a uint8 gray image, not {image.dtype} {image.shape}")
        pil = Image.frombytes("P", (image.shape[1], image.shape[0]), image.tobytes())
        pil.putpalette([c for rgb in palette for c in rgb])
    elif image.dtype == np.uint16 and image.ndim == 2:
        pil = Image.fromarray(image)  # mode I;16, written as 16-bit grayscale
    elif image.dtype == np.uint8:
        pil = Image.fromarray(image)
    else:
        raise ValueError(f"write_png: unsupported dtype/shape {image.dtype} {image.shape}")
    with atomic_path(path) as tmp:
        pil.save(tmp, format="PNG", compress_level=3)  # faster than the default 6 for slightly larger files (docs/render.md#speed)


def read_png(path: str | os.PathLike) -> np.ndarray:
    try:
        with Image.open(path) as im:
            return np.asarray(im)
    except (OSError, ValueError) as exc:
        raise LedsimError(f"cannot read image ({exc})", source=str(path)) from None

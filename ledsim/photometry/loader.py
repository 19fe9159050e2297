"""``load_photometry``: pick the reader by extension, else by content."""
from __future__ import annotations

from pathlib import Path

from ..errors import LedsimError
from ._text import decode, read_bytes
from .ies import looks_like_ies, read_ies
from .ldt import read_ldt
from .model import Photometry


def load_photometry(path) -> Photometry:
    """Read an IES LM-63 (``.ies``) or EULUMDAT (``.ldt``) file.

    Other extensions are sniffed: a leading ``IESNA``/``IES:`` line or a ``TILT=`` line means
    IES.  Every problem (missing/unreadable file, unknown format, malformed content) raises
    :class:`ledsim.errors.LedsimError` with ``source=str(path)`` and a one-line message.
    """
    src = str(path)
    data, sha = read_bytes(path)
    ext = Path(src).suffix.lower()
    if ext == ".ies":
        return read_ies(src, data, sha)
    if ext in (".ldt", ".eul"):
        return read_ldt(src, data, sha)
    text = decode(data[:65536])
    if looks_like_ies(text):
        return read_ies(src, data, sha)
    raise LedsimError(f"unknown photometry format (extension {ext or 'none'!r}; expected .ies or .ldt)",
                      source=src)

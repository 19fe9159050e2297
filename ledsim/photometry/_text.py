"""Shared helpers of the readers: bytes -> text, numbers with one-line errors."""
from __future__ import annotations

import hashlib
import math
from pathlib import Path

from ..errors import LedsimError


def read_bytes(path) -> tuple[bytes, str]:
    """File bytes and their sha256; every OS problem becomes one LedsimError line."""
    p = Path(path)
    try:
        data = p.read_bytes()
    except FileNotFoundError:
        raise LedsimError("no such file", source=str(path)) from None
    except IsADirectoryError:
        raise LedsimError("is a directory, not a photometry file", source=str(path)) from None
    except OSError as exc:
        raise LedsimError(f"cannot read file ({exc.strerror or exc})", source=str(path)) from None
    return data, hashlib.sha256(data).hexdigest()


def decode(data: bytes) -> str:
    """UTF-8 (BOM stripped) when valid, else Latin-1 (which never fails)."""
    if data.startswith(b"\xef\xbb\xbf"):
        data = data[3:]
    try:
        text = data.decode("utf-8")
    except UnicodeDecodeError:
        text = data.decode("latin-1")
    # a DOS end-of-file mark (Ctrl-Z) may trail old files
    return text.lstrip("\ufeff").replace("\x1a", "")


class Numbers:
    """Reads numbers from a token list with errors naming the field and the file."""

    def __init__(self, tokens: list[str], source: str, decimal_comma: bool = False):
        self.tokens = tokens
        self.pos = 0
        self.source = source
        self.decimal_comma = decimal_comma

    def error(self, message: str) -> LedsimError:
        return LedsimError(message, source=self.source)

    def left(self) -> int:
        return len(self.tokens) - self.pos

    def float(self, what: str) -> float:
        if self.pos >= len(self.tokens):
            raise self.error(f"file ends early: expected {what}")
        tok = self.tokens[self.pos]
        self.pos += 1
        return to_float(tok, what, self.source, self.decimal_comma)

    def int(self, what: str) -> int:
        x = self.float(what)
        if x != int(x):
            raise self.error(f"{what} must be a whole number, got {self.tokens[self.pos - 1]!r}")
        return int(x)

    def floats(self, n: int, what: str) -> list[float]:
        if self.left() < n:
            raise self.error(f"file ends early (truncated?): expected {n} {what}, found only {self.left()}")
        return [self.float(what) for _ in range(n)]


def to_float(tok: str, what: str, source: str, decimal_comma: bool = False) -> float:
    t = tok.strip()
    if decimal_comma:
        t = t.replace(",", ".")
    try:
        x = float(t)
    except ValueError:
        raise LedsimError(f"expected a number for {what}, got {tok.strip()[:40]!r}", source=source) from None
    if not math.isfinite(x):
        raise LedsimError(f"expected a finite number for {what}, got {tok.strip()[:40]!r}", source=source)
    return x

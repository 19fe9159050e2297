"""Typed reads from one TOML table, for the rig, camera and dataset configs.

A :class:`Table` refuses unknown keys (naming the known ones) and reads each key with its type and
range; every problem is one :class:`LedsimError` line naming the key as ``where.key`` (``where``
is the table: "" at the top level, "[camera]", "maps[town01]"). The caller adds the file name
(``LedsimError(..., source=path)``), so a message reads ``rig.toml: [camera].width must be ...``.
"""
from __future__ import annotations

import dataclasses
import math

from ..errors import LedsimError

# positions in a scene: ledsim's maps span a few hundred metres; a kilometre leaves margin, and
# keeps float32 vertex and ray arithmetic at millimetre precision (ulp at 1 km ~ 0.06 mm)
WORLD_LIMIT_M = 1000.0


def _is_number(value) -> bool:
    return isinstance(value, (int, float)) and not isinstance(value, bool)


class Table:
    def __init__(self, data, where: str, known, *, what: str = "a table"):
        if not isinstance(data, dict):
            raise LedsimError(f"{where} must be {what}")
        unknown = set(data) - set(known)
        if unknown:
            head = f"{where}: " if where else ""
            raise LedsimError(f"{head}unknown key(s) {', '.join(sorted(unknown))} (allowed: {', '.join(sorted(known))})")
        self.data, self.where = data, where

    def name(self, key: str) -> str:
        return f"{self.where}.{key}" if self.where else key

    def get(self, key: str, default=None):
        return self.data.get(key, default)

    def integer(self, key: str, default, minimum: int | None = None) -> int:
        value = self.data.get(key, default)
        if isinstance(value, bool) or not isinstance(value, int):
            raise LedsimError(f"{self.name(key)} must be a whole number, got {value!r}")
        if minimum is not None and value < minimum:
            raise LedsimError(f"{self.name(key)} must be at least {minimum}, got {value}")
        return value

    def number(self, key: str, default, *, positive: bool = False, minimum: float | None = None,
               maximum: float | None = None) -> float:
        """A finite int or float (> 0 if ``positive``, within ``minimum`` - ``maximum`` if given), as a float."""
        value = self.data.get(key, default)
        ok = _is_number(value) and math.isfinite(value)
        ok = ok and (not positive or value > 0) and _within(value, (minimum, maximum))
        if not ok:
            kind = "a positive number" if positive else "a number"
            if minimum is not None or maximum is not None:
                kind += " " + _range_text((minimum, maximum))
            raise LedsimError(f"{self.name(key)} must be {kind}, got {value!r}")
        return float(value)

    def boolean(self, key: str, default: bool) -> bool:
        value = self.data.get(key, default)
        if not isinstance(value, bool):
            raise LedsimError(f"{self.name(key)} must be true or false, got {value!r}")
        return value

    def string(self, key: str, default=None, *, what: str = "a string"):
        """A string (or ``default``, which may be None, when the key is absent)."""
        value = self.data.get(key, default)
        if key in self.data and not isinstance(value, str):
            raise LedsimError(f"{self.name(key)} must be {what}, got {value!r}")
        return value

    def vec3(self, key: str, default, *, limit_m: float = WORLD_LIMIT_M) -> tuple[float, float, float]:
        """Three finite numbers (metres), each within +-``limit_m``."""
        value = self.data.get(key, default)
        if not (isinstance(value, list) and len(value) == 3 and all(_is_number(x) for x in value)):
            raise LedsimError(f"{self.name(key)} must be a list of 3 numbers (metres), got {value!r}")
        if not all(math.isfinite(x) and abs(x) <= limit_m for x in value):
            raise LedsimError(f"{self.name(key)} must be 3 finite numbers within +-{limit_m:g} m, got {value!r}")
        return tuple(float(x) for x in value)

    def like(self, key: str, default, *, choices=None, within=None):
        """``key`` typed like its ``default`` (bool, whole number, finite number as float, string),
        in ``choices`` and in ``within`` = (lowest, highest) (either may be None) when given: the
        reader of the dataclass tables below."""
        value = self.data.get(key, default)
        if isinstance(default, bool):
            ok, kind = isinstance(value, bool), "a bool"
        elif isinstance(default, int):
            ok, kind = isinstance(value, int) and not isinstance(value, bool), "a whole number"
        elif isinstance(default, float):
            ok, kind = _is_number(value) and math.isfinite(value), "a finite float"
        else:
            ok, kind = isinstance(value, type(default)), f"a {type(default).__name__}"
        if not ok:
            raise LedsimError(f"{self.name(key)} must be {kind}, got {value!r}")
        if choices is not None and value not in choices:
            raise LedsimError(f"{self.name(key)} must be one of {', '.join(map(str, choices))}, got {value!r}")
        if within is not None and not _within(value, within):
            raise LedsimError(f"{self.name(key)} must be {_range_text(within)}, got {value!r}")
        return float(value) if isinstance(default, float) else value


def _within(value, within) -> bool:
    lowest, highest = within
    return (lowest is None or value >= lowest) and (highest is None or value <= highest)


def _range_text(within) -> str:
    lowest, highest = within
    if highest is None:
        return f">= {lowest:g}"
    return f"<= {highest:g}" if lowest is None else f"from {lowest:g} to {highest:g}"


def read_dataclass(cls, data, where: str, *, choices: dict | None = None, ranges: dict | None = None):
    """A frozen dataclass ``cls`` from a TOML table (None: all defaults): each field's default gives
    its type (:meth:`Table.like`); ``choices`` / ``ranges`` map field names to their allowed values
    and their (lowest, highest) bounds."""
    defaults = cls()
    if data is None:
        return defaults
    table = Table(data, where, [f.name for f in dataclasses.fields(cls)])
    choices, ranges = choices or {}, ranges or {}
    return dataclasses.replace(defaults, **{key: table.like(key, getattr(defaults, key), choices=choices.get(key),
                                                             within=ranges.get(key)) for key in data})

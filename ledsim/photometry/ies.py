"""IES LM-63 reader (1986, LM-63-1991, -1995, -2002, -2019) and an LM-63-2019 writer.

Our own implementation from the published file layout (see docs/photometry.md):
keyword lines up to ``TILT=``, then one token stream split on whitespace and commas.
"""
from __future__ import annotations

import re
from pathlib import Path

import numpy as np

from ._text import Numbers, decode, read_bytes
from .model import Photometry
from ..errors import LedsimError

_VERSIONS = {  # first-line marker -> version name
    "IESNA:LM-63-1995": "LM-63-1995",
    "IESNA:LM-63-2002": "LM-63-2002",
    "IES:LM-63-2019": "LM-63-2019",
    "IESNA91": "LM-63-1991",
}
_TYPES = {1: "C", 2: "B", 3: "A"}
_KEYWORD = re.compile(r"^\s*\[([^\]]*)\]\s?(.*)$")
_TILT = re.compile(r"^\s*TILT\s*=\s*(.*?)\s*$", re.IGNORECASE)
_SPLIT = re.compile(r"[\s,]+")


def _tokens(text: str) -> list[str]:
    return [t for t in _SPLIT.split(text) if t]


def looks_like_ies(text: str) -> bool:
    head = text.lstrip("\ufeff").lstrip()[:40].upper()
    return head.startswith(("IESNA", "IES:")) or any(_TILT.match(ln) for ln in text.splitlines()[:400])


def _read_tilt(nums: Numbers) -> dict:
    geometry = nums.int("TILT lamp-to-luminaire geometry")
    if geometry not in (1, 2, 3):
        raise nums.error(f"TILT lamp-to-luminaire geometry must be 1, 2 or 3, got {geometry}")
    n = nums.int("number of TILT angles")
    if n < 1:
        raise nums.error(f"number of TILT angles must be positive, got {n}")
    angles = nums.floats(n, "TILT angles")
    factors = nums.floats(n, "TILT multiplying factors")
    if any(b <= a for a, b in zip(angles, angles[1:])):
        raise nums.error("TILT angles must increase")
    return {"geometry": geometry, "angles": angles, "factors": factors}


def read_ies(path, data: bytes | None = None, sha256: str | None = None) -> Photometry:
    """Read an IES LM-63 file into a :class:`Photometry` (raises LedsimError on bad input)."""
    src = str(path)
    if data is None:
        data, sha256 = read_bytes(path)
    text = decode(data)
    lines = text.splitlines()
    if not lines:
        raise LedsimError("empty file", source=src)
    first = lines[0].strip()
    version = "LM-63-1986"
    start = 0
    for marker, name in _VERSIONS.items():
        if first.upper().startswith(marker):
            version, start = name, 1
            break
    else:
        if first.upper().startswith(("IESNA", "IES:")):
            version, start = first, 1
    keywords: dict[str, str] = {}
    text_lines: list[str] = []
    last_key = None
    tilt_idx = None
    for k in range(start, len(lines)):
        line = lines[k]
        m_tilt = _TILT.match(line)
        if m_tilt:
            tilt_idx = k
            break
        m = _KEYWORD.match(line)
        if m:
            key, value = m.group(1).strip().upper(), m.group(2).rstrip()
            if key == "MORE" and last_key is not None:
                keywords[last_key] += "\n" + value
            elif key in keywords:
                keywords[key] += "\n" + value
                last_key = key
            else:
                keywords[key] = value
                last_key = key
        elif line.strip():
            text_lines.append(line.rstrip())
    if tilt_idx is None:
        raise LedsimError("no TILT= line: not an IES LM-63 file (or its header is cut off)", source=src)
    if text_lines:
        keywords.setdefault("TEXT", "\n".join(text_lines))
    tilt_spec = _TILT.match(lines[tilt_idx]).group(1)
    nums = Numbers(_tokens("\n".join(lines[tilt_idx + 1:])), src)
    tilt = None
    if tilt_spec.upper() == "INCLUDE":
        tilt = _read_tilt(nums)
        tilt["source"] = "INCLUDE"
    elif tilt_spec.upper() != "NONE":
        if not tilt_spec:
            raise LedsimError("TILT= names no file (expected NONE, INCLUDE or a file name)", source=src)
        tpath = Path(path).parent / tilt_spec
        tdata, _ = read_bytes(tpath)
        tilt = _read_tilt(Numbers(_tokens(decode(tdata)), str(tpath)))
        tilt["source"] = str(tpath)
    lamps = nums.int("number of lamps")
    lumens = nums.float("lumens per lamp")
    multiplier = nums.float("candela multiplier")
    n_v = nums.int("number of vertical angles")
    n_h = nums.int("number of horizontal angles")
    ptype_code = nums.int("photometric type")
    units = nums.int("units type")
    width = nums.float("luminous width")
    length = nums.float("luminous length")
    height = nums.float("luminous height")
    ballast = nums.float("ballast factor")
    version_field = nums.float("version-dependent field (ballast-lamp factor / future use / file generation)")
    watts = nums.float("input watts")
    if ptype_code not in _TYPES:
        raise nums.error(f"unknown photometric type {ptype_code} (expected 1 = C, 2 = B, 3 = A)")
    if units not in (1, 2):
        raise nums.error(f"unknown units type {units} (expected 1 = feet, 2 = metres)")
    if n_v < 2:
        raise nums.error(f"number of vertical angles must be at least 2, got {n_v}")
    if n_h < 1:
        raise nums.error(f"number of horizontal angles must be at least 1, got {n_h}")
    if n_v * n_h > 50_000_000:
        raise nums.error(f"implausible angle counts {n_v} x {n_h}")
    v = nums.floats(n_v, "vertical angles")
    h = nums.floats(n_h, "horizontal angles")
    values = nums.floats(n_v * n_h, f"candela values ({n_h} rows of {n_v})")
    if nums.left():
        raise nums.error(f"{nums.left()} values after the candela table: the header's counts "
                         f"({n_v} vertical x {n_h} horizontal angles) do not match the data")
    cd = np.asarray(values, dtype=float).reshape(n_h, n_v) * (multiplier * ballast)
    # note: the version-dependent field (ballast-lamp factor in 1995) is never applied
    meta = {
        "version": version, "lamps": lamps, "lumens_per_lamp": lumens, "candela_multiplier": multiplier,
        "units": "feet" if units == 1 else "metres", "width": width, "length": length, "height": height,
        "ballast_factor": ballast, "version_field": version_field, "input_watts": watts, "tilt": tilt,
    }
    return Photometry(_TYPES[ptype_code], h, v, cd, path=src, sha256=sha256 or "", keywords=keywords,
                      absolute=(lumens == -1), format=f"IES {version}", meta=meta)


# --------------------------------------------------------------------------- writer


def _fmt(x: float, decimals: int) -> str:
    s = f"{x:.{decimals}f}"
    if "." in s:
        s = s.rstrip("0").rstrip(".")
    return "0" if s in ("-0", "") else s


def _rows(values, decimals: int, per_line: int = 10) -> list[str]:
    vals = [_fmt(float(x), decimals) for x in values]
    return [" ".join(vals[i:i + per_line]) for i in range(0, len(vals), per_line)]


def write_ies(path, h_deg, v_deg, candela, *, photometric_type: str = "A", keywords: dict | None = None,
              lamps: int = 1, lumens_per_lamp: float = -1.0, multiplier: float = 1.0, units: int = 2,
              width: float = 0.0, length: float = 0.0, height: float = 0.0, ballast_factor: float = 1.0,
              file_generation: str = "1.00010", input_watts: float = 0.0, decimals: int = 1,
              angle_decimals: int = 4, newline: str = "\r\n") -> Path:
    """Write an IES LM-63-2019 file (type A or C; B works too) and return its path.

    ``candela[i, j]`` is the intensity at horizontal angle ``h_deg[i]`` and vertical angle
    ``v_deg[j]`` (type C: C-plane and gamma), in cd *before* the multiplier (the file stores
    candela / multiplier).  ``lumens_per_lamp=-1`` marks absolute photometry.  The
    file-generation field defaults to 1.00010 ("computer simulation" in LM-63-2019).
    Output is deterministic: the same arguments give the same bytes.
    """
    code = {"C": 1, "B": 2, "A": 3}.get(str(photometric_type).upper())
    if code is None:
        raise LedsimError(f"unknown photometric type {photometric_type!r} (expected A, B or C)", source=str(path))
    h = np.asarray(h_deg, dtype=float).ravel()
    v = np.asarray(v_deg, dtype=float).ravel()
    cd = np.asarray(candela, dtype=float)
    if cd.shape != (len(h), len(v)):
        raise LedsimError(f"candela shape {cd.shape} != ({len(h)}, {len(v)})", source=str(path))
    kw = {"TEST": "none", "TESTLAB": "none", "ISSUEDATE": "2026-01-01", "MANUFAC": "ledsim"}
    kw.update({k.upper(): str(val) for k, val in (keywords or {}).items()})
    out = ["IES:LM-63-2019"]
    for key, value in kw.items():
        parts = str(value).split("\n")
        out.append(f"[{key}] {parts[0]}".rstrip())
        out += [f"[MORE] {p}".rstrip() for p in parts[1:]]
    out.append("TILT=NONE")
    out.append(f"{lamps} {_fmt(lumens_per_lamp, 3)} {_fmt(multiplier, 6)} {len(v)} {len(h)} {code} {units} "
               f"{_fmt(width, 4)} {_fmt(length, 4)} {_fmt(height, 4)}")
    out.append(f"{_fmt(ballast_factor, 4)} {file_generation} {_fmt(input_watts, 2)}")
    out += _rows(v, angle_decimals)
    out += _rows(h, angle_decimals)
    for row in cd:
        out += _rows(row / multiplier, decimals)
    p = Path(path)
    p.parent.mkdir(parents=True, exist_ok=True)
    p.write_bytes((newline.join(out) + newline).encode("utf-8"))
    return p


__all__ = ["read_ies", "write_ies", "looks_like_ies"]

"""Photometry: IES LM-63 / EULUMDAT files as interpolated candela distributions.

    from ledsim.photometry import load_photometry, Photometry
    p = load_photometry("photometry/high_beam_r112.ies")
    p.intensity_hv(h_deg, v_deg)   # cd at automotive H (right +), V (up +)
    p.intensity_dir(d)             # cd toward unit vectors in lamp axes (x fwd, y left, z up)

Submodules are imported lazily so ``ledsim --help`` stays fast.
"""
from __future__ import annotations

import importlib

_EXPORTS = {
    "load_photometry": "loader",
    "Photometry": "model",
    "hv_to_dir": "model",
    "dir_to_hv": "model",
    "write_ies": "ies",
    "read_ies": "ies",
    "write_ldt": "ldt",
    "read_ldt": "ldt",
    "check_beam": "regulation",
    "check_passing_beam": "regulation",
    "check_driving_beam": "regulation",
}

__all__ = sorted(_EXPORTS)


def __getattr__(name):
    mod = _EXPORTS.get(name)
    if mod is None:
        raise AttributeError(f"module 'ledsim.photometry' has no attribute {name!r}")
    value = getattr(importlib.import_module(f".{mod}", __name__), name)
    globals()[name] = value
    return value


def __dir__():
    return sorted(list(globals()) + __all__)

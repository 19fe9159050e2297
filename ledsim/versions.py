"""The software a render or a dataset was made with: recorded next to the outputs (camera_params.json,
dataset.json), because decoded pixels may differ in the last bits between these versions and CPUs.

Read from the installed distributions' metadata, so asking does not import Mitsuba or drjit
(``ledsim.dataset`` must not).
"""
from __future__ import annotations

import platform
from importlib import metadata

DISTRIBUTIONS = ("mitsuba", "drjit", "numpy", "OpenEXR")


def package_versions() -> dict[str, str]:
    """ledsim, python and each of :data:`DISTRIBUTIONS` -> its version ("absent" when not installed)."""
    from . import __version__

    out = {"ledsim": __version__, "python": platform.python_version()}
    for name in DISTRIBUTIONS:
        try:
            out[name] = metadata.version(name)
        except metadata.PackageNotFoundError:
            out[name] = "absent"
    return out

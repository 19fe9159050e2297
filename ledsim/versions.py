"""The software a render or a dataset was made with: recorded next to the outputs (camera_params.json,
dataset.json), because decoded pixels may differ in the last bits between these versions and CPUs.

Read from the installed distributions' metadata, so asking does not import Mitsuba or drjit
(``ledsim.dataset`` must not).
"""
from __future__ import annotations

import platform
from importlib import metadata

LEDSIM_VERSION = "0.1.0"   # ledsim.__version__; pyproject.toml states it for the package
DISTRIBUTIONS = ("mitsuba", "drjit", "numpy", "OpenEXR")


def package_versions() -> dict[str, str]:
    """ledsim, python and each of :data:`DISTRIBUTIONS` -> its version ("absent" when not installed)."""
    out = {"ledsim": LEDSIM_VERSION, "python": platform.python_version()}
    for name in DISTRIBUTIONS:
        try:
            out[name] = metadata.version(name)
        except metadata.PackageNotFoundError:
            out[name] = "absent"
    return out

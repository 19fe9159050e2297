"""Shared fixtures: tiny rigs and photometry files so render tests run in seconds."""
import os
from pathlib import Path

import numpy as np
import pytest

REPO = Path(__file__).resolve().parents[1]
SCENES = REPO / "scenes"
PHOTOMETRY = REPO / "photometry"

os.environ.setdefault("DRJIT_NUM_THREADS", "2")


@pytest.fixture(scope="session")
def uniform_ies(tmp_path_factory) -> Path:
    """Type A file: 10,000 cd in every direction within H +-80, V +-60 deg."""
    from ledsim.photometry import write_ies

    path = tmp_path_factory.mktemp("photometry") / "uniform_10kcd.ies"
    h = np.arange(-80, 80.1, 2.0)
    v = np.arange(-60, 60.1, 2.0)
    write_ies(path, h, v, np.full((len(h), len(v)), 10000.0), keywords={"TEST": "uniform 10 kcd"})
    return path


def write_rig(path: Path, *, width=64, height=36, fov=60.0, hd_photometry="", hd_offset=(0.0, 0.7, -0.5),
              hd_pitch=0.0, lamps=None, preset="nsdd", camera_position=(0.0, 0.0, 1.4)) -> Path:
    lines = [
        "[camera]", f"width = {width}", f"height = {height}", f"fov_h_deg = {fov}",
        f"position = {list(camera_position)}",
        "[hd_module]", f'preset = "{preset}"', f'photometry = "{hd_photometry}"',
        f"offset = {list(hd_offset)}", f"pitch_deg = {hd_pitch}",
    ]
    for name, (file, offset) in (lamps or {}).items():
        lines += [f"[lamps.{name}]", f'photometry = "{file}"', f"offset = {list(offset)}"]
    path.write_text("\n".join(lines) + "\n")
    return path

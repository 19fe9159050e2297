"""Shared fixtures: tiny rigs and photometry files so render tests run in seconds."""
from pathlib import Path

import numpy as np
import pytest


@pytest.fixture(scope="session")
def uniform_ies(tmp_path_factory) -> Path:
    """Type A file: 10,000 cd in every direction within H +-80, V +-60 deg."""
    from ledsim.photometry import write_ies

    path = tmp_path_factory.mktemp("photometry") / "uniform_10kcd.ies"
    h = np.arange(-80, 80.1, 2.0)
    v = np.arange(-60, 60.1, 2.0)
    write_ies(path, h, v, np.full((len(h), len(v)), 10000.0), keywords={"TEST": "uniform 10 kcd"})
    return path



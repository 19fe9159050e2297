import pytest
import torch

torch.set_num_threads(1)


@pytest.fixture(scope="session")
def tiny_root(tmp_path_factory):
    """A small dataset in the NSDD / ledsim layout (HB and Pattern, train/val/test, 4 frames)."""
    from led_depth.data import write_synthetic
    return write_synthetic(tmp_path_factory.mktemp("nsdd"), frames=4, size=(32, 48))

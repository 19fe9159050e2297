"""The pattern's reference image (led_depth/reference.py) is what ledsim renders of the pattern on a
wall at the reference distance, seen through the dataset's camera; a model with the ``reference``
channel trains, and its checkpoint carries the image."""
import numpy as np
import pytest
import torch

from led_depth.errors import LedDepthError
from led_depth.reference import REFERENCE_DISTANCE_M, reference_image
from led_depth.train import TrainConfig, model_from_checkpoint, train

from test_reproduce import DATA, REPO


@pytest.fixture(scope="module")
def tiny_data(tmp_path_factory):
    from ledsim.dataset.config import load_config
    from ledsim.dataset.generate import generate

    folder = tmp_path_factory.mktemp("refdata")
    (folder / "data.toml").write_text(DATA)
    summary = generate(load_config(folder / "data.toml"), folder / "data", workers=1, progress=False, log=lambda m: None)
    assert summary.complete
    return folder / "data"


def test_reference_is_the_pattern_on_a_wall_at_the_reference_distance(tiny_data):
    """Against scenes/wall.xml at the same distance rendered by ledsim.render_scene with the dataset's
    camera and the same sample seed: the same lit pixels and, normalised and encoded the same way,
    the same values (the walls differ in reflectance only, which the normalisation removes; 0.01
    leaves room for the float sums of two differently built scenes)."""
    import ledsim

    ref = reference_image(tiny_data, "Pattern")
    assert ref.shape == (24, 32) and ref.dtype == np.float32 and 0.0 <= ref.min() and ref.max() == 1.0
    wall = ledsim.render_scene(REPO / "scenes" / "wall.xml", ["checker0.5"], params={"distance": REFERENCE_DISTANCE_M},
                               width=32, height=24, spp=16, ambient_lux=0.0, seed=0).luminance("checker0.5")
    lit = wall > 0
    assert np.array_equal(ref > 0, lit)
    expected = np.clip(wall / np.percentile(wall[lit], 99), 0, 1) ** (1 / 2.2)
    assert np.abs(ref - expected)[lit].mean() < 0.01
    # the high beams have no cells but a reference all the same; an unknown folder is refused
    assert reference_image(tiny_data, "HB").max() == 1.0
    with pytest.raises(LedDepthError, match="needs one illumination folder of the dataset"):
        reference_image(tiny_data, "Nope")


def test_a_model_with_the_reference_channel_trains_and_its_checkpoint_carries_it(tiny_data, tmp_path):
    cfg = TrainConfig.from_preset("tiny", root=str(tiny_data), out=str(tmp_path / "run"), epochs=1, size=None,
                                  extra_channels=("xy", "reference"), progress=False)
    res = train(cfg)
    model, saved = model_from_checkpoint(res["best"])
    assert tuple(saved.extra_channels) == ("xy", "reference")
    assert torch.equal(model.reference[0, 0], torch.from_numpy(reference_image(tiny_data, "Pattern")))
    assert model.net.inc[0].weight.shape[1] == 6   # RGB + x + y + reference

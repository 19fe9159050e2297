"""The smallest documented chain: configs/default.toml's frames train with the `cpu` preset as it
is, and the default DataLoader never has more workers than CPUs."""
import json
import os
from pathlib import Path

import pytest

from ledsim.dataset.config import load_config

from led_depth.data import write_synthetic
from led_depth.errors import LedDepthError
from led_depth.train import PRESETS, TrainConfig, default_workers, train

REPO = Path(__file__).resolve().parents[2]


def test_default_config_is_the_cpu_presets_input():
    cfg = load_config(REPO / "configs" / "default.toml")
    # rendered in the window: 160x160 frames, what the cpu preset's protocol takes with no crop
    assert cfg.window is not None and cfg.window.size == (160, 160) and cfg.window.crop == (640, 640)
    p = TrainConfig.from_preset("cpu").protocol()
    assert p.is_prewindowed(160, 160)
    assert p.for_frame(160, 160).out_size(160, 160) == (160, 160)
    # without the window the cpu preset refuses the frame: the check can fail
    with pytest.raises(LedDepthError, match="crop 640x640 is larger than the 90x160 frame"):
        p.out_size(90, 160)


def test_cpu_preset_trains_on_windowed_frames(tmp_path):
    root = write_synthetic(tmp_path / "ds", splits=("train", "val"), frames=2, size=(160, 160))
    window = {"crop": [640, 640], "size": [160, 160]}
    for cam in (root / ill / split / "town0" / "camera_params" for ill in ("HB", "Pattern") for split in ("train", "val")):
        cam.mkdir()
        for k in range(2):
            (cam / f"{k}.json").write_text(json.dumps({"window": window}))
    res = train(TrainConfig.from_preset("cpu", root=str(root), out=str(tmp_path / "run"), epochs=1, max_steps=1,
                                        progress=False))
    assert res["history"][0]["epoch"] == 1 and res["best_rmse"] > 0


def test_default_workers_never_above_the_cpus():
    cpus = len(os.sched_getaffinity(0))
    assert default_workers() == min(4, cpus) and TrainConfig().workers == default_workers()
    assert PRESETS["cpu"]["workers"] <= 2

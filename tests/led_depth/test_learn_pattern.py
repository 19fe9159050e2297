"""led-depth learn-pattern (led_depth/learn.py): the parts against hand values, then the whole
command on a tiny scene-lights dataset (the wall at 5-30 m, 64x36, 2 spp; 2 training frames, 1
validation frame, unet_tiny, 2 epochs): the loop runs, P moves, the energy and glare limits hold,
the written pattern renders, a second run resumes, a changed config is refused."""
from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
import torch

from ledsim.io import read_exr
from led_depth.errors import LedDepthError
from led_depth.learn import ControlMatrix, StraightThroughCamera, spread, srgb_slope

REPO = Path(__file__).resolve().parents[2]

MAP = """
[[maps]]
name = "{name}"
split = "{split}"
frames = {frames}
scene = "%s"
[maps.vary]
distance = [5.0, 30.0]
""" % (REPO / "scenes" / "wall.xml")
DATA = """
name = "learn-tiny"
seed = 3
width = 64
height = 36
spp = 2
ambient_lux = 0.5
rig = "nsdd"

[illuminations]
Scene = "scene-lights"
Pattern = "checker1.0"
""" + MAP.format(name="wall", split="train", frames=2) + MAP.format(name="wall_val", split="val", frames=1)

LEARN = """
data = "data.toml"
root = "ds"
seed = 1

[pattern]
lr = {lr}

[train]
preset = "tiny"
epochs = 2
batch_size = 2
crop = "none"
size = [36, 64]
"""


def test_control_matrix_holds_the_budget_and_the_free_pixels():
    rng = np.random.default_rng(0)
    free = rng.random((28, 132)) > 0.1
    control = ControlMatrix(rng.random((28, 132)), free, 0.5)
    with torch.no_grad():
        control.logit.add_(torch.as_tensor(rng.normal(0, 3, (28, 132)), dtype=torch.float32))
    p = control().detach().numpy()
    assert abs(p.astype(np.float64).mean() - 0.5) < 1e-6
    assert p.min() >= 0 and p.max() <= 1 and not p[~free].any()


def test_srgb_slope_is_the_encoding_curves_derivative():
    """Central differences of srgb_encode at linear values on both branches, evaluated at the
    encoded value; 0 at full scale."""
    from ledsim.render.outputs import srgb_encode

    x = np.array([0.001, 0.003, 0.01, 0.1, 0.5, 0.9], np.float64)
    h = 1e-3 * x   # float32 curve: a step relative to x keeps its rounding 1e-4 of the slope
    fd = (srgb_encode(x + h).astype(np.float64) - srgb_encode(x - h).astype(np.float64)) / (2 * h)
    got = srgb_slope(torch.as_tensor(srgb_encode(x).astype(np.float64))).numpy()
    assert np.allclose(got, fd, rtol=1e-3)
    assert float(srgb_slope(torch.tensor([1.0]))) == 0.0


def test_straight_through_camera_forward_is_the_8_bit_image():
    from ledsim.render.outputs import encode_ldr

    hdr = torch.as_tensor(np.random.default_rng(2).random((4, 5, 3)) * 6.0, dtype=torch.float32).requires_grad_()
    out = StraightThroughCamera.apply(hdr, lambda x: encode_ldr(x, 5.0), 5.0)
    assert np.array_equal((out.detach().numpy() * 255).round().astype(np.uint8), encode_ldr(hdr.detach().numpy(), 5.0))
    out.sum().backward()
    saturated = hdr.detach() > 5.0
    assert (hdr.grad[saturated] == 0).all() and (hdr.grad[~saturated] > 0).all()


def test_spread_takes_evenly_spaced_frames():
    assert spread(list(range(10)), 3) == [0, 4, 9] and spread(list(range(4)), 9) == [0, 1, 2, 3]
    assert spread(list(range(5)), None) == [0, 1, 2, 3, 4] and spread(list(range(7)), 1) == [0]


@pytest.fixture(scope="module")
def tiny(tmp_path_factory):
    from ledsim.dataset import generate, load_config

    tmp = tmp_path_factory.mktemp("learn")
    (tmp / "data.toml").write_text(DATA)
    s = generate(load_config(tmp / "data.toml"), tmp / "ds", workers=1, progress=False, log=lambda m: None)
    assert s.complete and s.made == 3, s.text()
    return tmp


def _config(tmp: Path, lr: float = 0.5) -> Path:
    path = tmp / f"learn_{lr}.toml"
    path.write_text(LEARN.format(lr=lr))
    return path


def test_learn_pattern_runs_holds_limits_and_renders(tiny, capsys):
    from led_depth.cli import main
    from ledsim.cli import main as ledsim_main
    from ledsim.headlight import module_preset, parse_illumination, pattern_matrix
    from ledsim.render import RigLamps
    from ledsim.spectra import luminance
    from led_depth.inputs import read_hdr
    from ledsim.rig import Rig
    from led_depth.learned_pattern import glare_rule_pixels

    out = tiny / "out"
    assert main(["learn-pattern", str(_config(tiny)), "--out", str(out), "--quiet"]) == 0
    res = json.loads((out / "result.json").read_text())
    p = read_exr(out / "pattern.exr")["Y"]
    assert res["epochs"] == 2 and len(res["history"]) == 2 and np.isfinite(res["history"][-1]["val_rmse"])
    assert abs(res["energy"] - 0.5) < 1e-6 and abs(p.astype(np.float64).mean() - 0.5) < 1e-6
    # the pixels toward zone III / B50L are off: no more light there than P = 0 sends
    assert res["glare"]["zone_III_worst_cd"] == res["glare_at_P0"]["zone_III_worst_cd"]
    assert res["glare"]["B50L_cd"] == res["glare_at_P0"]["B50L_cd"]
    # gradients reached P: it left its start (the checker clipped to [0.1, 0.9], shifted to the budget)
    rig = Rig.load("nsdd")
    free = ~glare_rule_pixels(RigLamps(rig), rig)
    assert not p[~free].any() and res["pixels_held_off"] == int((~free).sum())
    start = ControlMatrix(pattern_matrix("checker1.0", module_preset("nsdd")), free, 0.5)
    assert np.abs(p - start().detach().numpy()).max() > 1e-3
    assert (out / "pattern.png").stat().st_size > 1000 and len(list((out / "captures").rglob("*.npz"))) == 3
    # the written file is P as ledsim projects it, and it renders
    assert np.array_equal(pattern_matrix(res["pattern"], module_preset("nsdd")), p)
    assert ledsim_main(["render", str(REPO / "scenes" / "wall.xml"), "-D", "distance=10", "-p", res["pattern"],
                        "-p", "scene-lights", "--width", "32", "--height", "18", "--spp", "1", "--no-preview", "-q",
                        "--out", str(tiny / "render")]) == 0
    lum = {spec: luminance(read_hdr(tiny / "render" / parse_illumination(spec).name / "hdr_color.exr"))
           for spec in (res["pattern"], "scene-lights")}
    module_light = lum[res["pattern"]] - lum["scene-lights"]
    assert np.isfinite(module_light).all() and (module_light > 0).sum() >= 8   # the 35 x 7 deg field: ~3 % of a 120 deg view
    # a second run resumes from last.pt: no epoch again, the same P
    assert main(["learn-pattern", str(_config(tiny)), "--out", str(out), "--quiet"]) == 0
    assert np.array_equal(read_exr(out / "pattern.exr")["Y"], p)
    assert json.loads((out / "result.json").read_text())["history"] == res["history"]
    # another config in the same folder is refused in one line
    capsys.readouterr()
    assert main(["learn-pattern", str(_config(tiny, lr=0.25)), "--out", str(out), "--quiet"]) == 2
    err = capsys.readouterr().err.strip()
    assert "lr_pattern" in err and len(err.splitlines()) == 1


@pytest.mark.parametrize("text, what", [
    ('root = "ds"', "'data' is required"),
    ('data = "d.toml"\nroot = "ds"\nfoo = 1', "unknown key"),
    ('data = "d.toml"\nroot = "ds"\nseed = -1', "seed"),
    ('data = "d.toml"\nroot = "ds"\nframes = 0', "frames"),
    ('data = "d.toml"\nroot = "ds"\n[pattern]\nlr = 0', "pattern.lr"),
    ('data = "d.toml"\nroot = "ds"\n[pattern]\nglare_rules = 1', "glare_rules"),
    ('data = "d.toml"\nroot = "ds"\n[input]\ncamera = "log"', "log"),
    ('data = "d.toml"\nroot = "ds"\n[train]\ntrain_mask = "lit"', "train_mask"),
    ('data = "d.toml"\nroot = "ds"\n[train]\ninput = {}', "learn-pattern's own"),
    ('data = "d.toml"\nroot = "ds"\n[train]\nepochs = "x"', "epochs"),
])
def test_bad_config_is_one_line(tmp_path, text, what):
    from led_depth.learn_config import load_learn_config

    path = tmp_path / "c.toml"
    path.write_text(text)
    with pytest.raises(LedDepthError, match=what):
        load_learn_config(path)


def test_bad_budget_and_unknown_pattern_are_one_line(tiny, capsys):
    from led_depth.cli import main

    for text, what in (('budget = "full"', "share of pixels"), ('init = "nope"', "pattern.init: unknown pattern")):
        path = tiny / "bad.toml"
        path.write_text(LEARN.format(lr=0.5).replace("[pattern]", f"[pattern]\n{text}"))
        capsys.readouterr()
        assert main(["learn-pattern", str(path), "--out", str(tiny / "bad_out"), "--quiet"]) == 2
        err = capsys.readouterr().err.strip()
        assert what in err and len(err.splitlines()) == 1
        assert not (tiny / "bad_out").exists()   # refused before anything is written


@pytest.mark.slow
def test_resume_after_sigterm_and_epochs_equal_an_uninterrupted_run(tiny):
    """SIGTERM while the captures are made: exit 130, one line, nothing half-written; the same
    command then finishes. A run stopped after epoch 1 and resumed to 2 gives the uninterrupted
    run's P bit for bit (in one process: the same torch threads)."""
    import os
    import signal
    import subprocess
    import sys
    import time

    from led_depth.cli import main

    out = tiny / "term"
    cmd = [sys.executable, "-m", "led_depth.cli", "learn-pattern", str(_config(tiny)), "--out", str(out), "--quiet"]
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            env={**os.environ, "PYTHONPATH": str(REPO)})
    deadline = time.time() + 240
    while not list((out / "captures").rglob("*.npz")) and proc.poll() is None:
        assert time.time() < deadline, "no capture made in time"
        time.sleep(0.05)
    proc.send_signal(signal.SIGTERM)
    _, err = proc.communicate(timeout=120)
    assert proc.returncode == 130, err[-2000:]
    assert err.strip().splitlines()[-1] == "led-depth: interrupted" and "Traceback" not in err, err[-2000:]
    assert not list(out.rglob(".*.tmp*")) and not (out / "result.json").exists()
    assert main(["learn-pattern", str(_config(tiny)), "--out", str(out), "--quiet"]) == 0
    assert json.loads((out / "result.json").read_text())["epochs"] == 2

    whole, parts = tiny / "whole", tiny / "parts"
    assert main(["learn-pattern", str(_config(tiny)), "--out", str(whole), "--quiet"]) == 0
    one = tiny / "one_epoch.toml"
    one.write_text(LEARN.format(lr=0.5).replace("epochs = 2", "epochs = 1"))
    assert main(["learn-pattern", str(one), "--out", str(parts), "--quiet"]) == 0
    assert main(["learn-pattern", str(_config(tiny)), "--out", str(parts), "--quiet"]) == 0
    assert np.array_equal(read_exr(parts / "pattern.exr")["Y"], read_exr(whole / "pattern.exr")["Y"])
    assert [r["val_rmse"] for r in json.loads((parts / "result.json").read_text())["history"]] == \
        [r["val_rmse"] for r in json.loads((whole / "result.json").read_text())["history"]]

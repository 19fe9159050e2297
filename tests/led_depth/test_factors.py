"""The factor study of led-depth reproduce: runs planned per factor and changed domain, each trained
with its factor's changes and evaluated on its own folder, the table against hand-made expectations,
and every [factors] key checked before a run."""
import json
import shutil

import pytest
import torch

from led_depth.reproduce import plan_runs, reproduce
from led_depth.reproduce_config import load_config

from test_reproduce import DATA, REPRO, finished  # noqa: F401  (the module's tiny rendered study)
from test_reproduce_config import one_line_exit_2

FACTORS = """
[factors.xy]
about = "pixel coordinates as two more input channels"
train = {extra_channels = ["xy"]}
[factors.log]
Pattern = {input = {camera = "log"}}
[factors.hb_frames]
folders = {Pattern = "HB"}
"""


def _study(folder, factors: str = FACTORS):
    (folder / "data.toml").write_text(DATA)
    text = REPRO.format(epochs=1).replace("fractions = [0.5]", "fractions = []").replace("hb_shares = [0.5]", "hb_shares = []")
    (folder / "study.toml").write_text(text + factors)
    return folder / "study.toml"


@pytest.fixture(scope="module")
def study(finished, tmp_path_factory):   # noqa: F811
    folder = tmp_path_factory.mktemp("factors")
    shutil.copytree(finished[0] / "out" / "data", folder / "out" / "data")   # same frames: nothing to render
    cfg = load_config(_study(folder))
    return folder, reproduce(cfg, folder / "out", progress=False, log=lambda m: None)


def test_runs_per_factor_and_changed_domain(tmp_path):
    names = [r.name for r in plan_runs(load_config(_study(tmp_path)))]
    assert names == ["HB_s0", "Pattern_s0", "HB_s1", "Pattern_s1",
                     "xy/HB_s0", "xy/Pattern_s0", "xy/HB_s1", "xy/Pattern_s1",
                     "log/Pattern_s0", "log/Pattern_s1", "hb_frames/Pattern_s0", "hb_frames/Pattern_s1"]


def test_factor_runs_train_what_the_factor_says(study):
    folder, summary = study
    runs = folder / "out" / "runs"
    first_conv = [v for k, v in torch.load(runs / "xy" / "HB_s0" / "best.pt", weights_only=False)["model"].items()
                  if k.endswith("inc.0.weight")][0]
    assert first_conv.shape[1] == 5                       # RGB + x + y
    log_cfg = json.loads((runs / "log" / "Pattern_s0" / "config.json").read_text())
    assert log_cfg["input"]["camera"] == "log" and log_cfg["train_illumination"] == "Pattern"
    hb_cfg = json.loads((runs / "hb_frames" / "Pattern_s0" / "config.json").read_text())
    assert hb_cfg["train_illumination"] == "HB" and hb_cfg["val_illumination"] == "HB"
    assert set(summary["runs"]["hb_frames/Pattern_s0"]["eval"]) == {"HB"}   # tested on its own folder only
    assert summary["complete"] and summary["runs_done"] == 12


def test_factor_table_by_hand(study):
    _, summary = study
    table, runs = summary["factors"], summary["runs"]
    roi = {k: [runs[f"{k}_s{s}"]["eval"][k]["roi"]["rmse"] for s in (0, 1)] for k in ("HB", "Pattern")}
    assert table["baseline"]["regions"]["roi"]["hb"][0] == pytest.approx(sum(roi["HB"]) / 2)
    # the Pattern side of hb_frames trains the HB frames with the HB runs' seeds: the same models
    hb_frames = table["hb_frames"]["regions"]["roi"]
    assert hb_frames["pattern"][0] == pytest.approx(sum(roi["HB"]) / 2, rel=1e-6)
    assert hb_frames["pattern_vs_hb"]["relative_change"] == pytest.approx(0.0, abs=1e-6)
    # a factor that leaves HB alone takes the baseline's HB runs; its Pattern side is its own
    log = table["log"]
    assert log["changes"] == ["Pattern"] and log["regions"]["roi"]["hb"] == table["baseline"]["regions"]["roi"]["hb"]
    own = [runs[f"log/Pattern_s{s}"]["eval"]["Pattern"]["roi"]["rmse"] for s in (0, 1)]
    assert log["regions"]["roi"]["pattern"][0] == pytest.approx(sum(own) / 2)
    assert set(log["regions"]["roi"]["vs_baseline"]) == {"Pattern"}
    assert table["xy"]["train_hours"] > 0
    text = (study[0] / "out" / "report" / "report.md").read_text()
    assert "## Factor study" in text and "| hb_frames | Pattern |" in text


@pytest.mark.parametrize("factors, message", [
    ("[factors.a]\nabout = 'x'\n", "[factors.a] changes nothing"),
    ("[factors.a]\nPatern = {epochs = 2}\n", "[factors.a] unknown key(s) Patern"),
    ("[factors.a]\nfolders = {Pattern = 'Nope'}\n", "[factors.a].folders maps domains"),
    ("[factors.a]\ntrain = {seed = 3}\n", "unknown or reproduce-managed [factors.a] key(s) seed"),
    ("[factors.a]\ntrain = {epochs = 'two'}\n", "[factors.a].epochs must be a whole number"),
    ("[factors.a]\ntrain = {extra_channels = ['z']}\n", "[factors.a] extra channels must be distinct names of xy"),
    ("[factors.a]\nPattern = {input = {camera = 'film'}}\n", "[factors.a] input.camera must be one of"),
    ("[factors.a]\ntrain = 3\n", "[factors.a].train must be a table"),
    ("[factors]\na = 1\n", "[factors.a] must be a table"),
])
def test_factor_config_errors_are_one_line(tmp_path, capsys, factors, message):
    one_line_exit_2(_study(tmp_path, factors), tmp_path, capsys, message)

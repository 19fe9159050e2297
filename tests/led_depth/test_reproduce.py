"""led-depth reproduce: the experiment end to end on a tiny rendered dataset, resume, config errors,
and the dataset diagnostics against hand-made images."""
import json
import os
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from led_depth.cli import main
from led_depth.errors import LedDepthError
from led_depth.reproduce import plan_runs, reproduce
from led_depth.reproduce_config import base_config, eval_options, load_config
from led_depth.seedstats import compare, mean_std

REPO = Path(__file__).resolve().parents[2]

DATA = f"""
name = "tiny-repro"
seed = 0
frames_per_map = 2
width = 32
height = 24
spp = 1
max_depth = 2
ambient_lux = 0.5
rig = "nsdd"
[illuminations]
HB = "hb"
Pattern = "checker0.5"
[[maps]]
name = "wall"
split = "train"
scene = "{REPO}/scenes/wall.xml"
[maps.vary]
distance = [5.0, 40.0]
[[maps]]
name = "wall_val"
split = "val"
scene = "{REPO}/scenes/wall.xml"
[[maps]]
name = "road"
split = "test"
scene = "{REPO}/scenes/flat_road.xml"
"""

REPRO = """
name = "tiny"
dataset = "data.toml"
dataset_workers = 1
seeds = [0, 1]
fractions = [0.5]
hb_shares = [0.5]
mix_seeds = [0]
[train]
preset = "tiny"
epochs = {epochs}
size = "none"
workers = 0
[eval]
workers = 0
masks = ["roi", "oroi", "full", "lit"]
"""


def _write_configs(folder: Path, epochs: int = 1) -> Path:
    (folder / "data.toml").write_text(DATA)
    (folder / "repro.toml").write_text(REPRO.format(epochs=epochs))
    return folder / "repro.toml"


@pytest.fixture(scope="module")
def finished(tmp_path_factory):
    folder = tmp_path_factory.mktemp("repro")
    cfg = load_config(_write_configs(folder))
    summary = reproduce(cfg, folder / "out", progress=False, log=lambda m: None)
    return folder, cfg, summary


def test_runs_in_headline_order():
    cfg = load_config(_write_configs(Path(os.environ.get("TMPDIR", "/tmp"))))
    names = [r.name for r in plan_runs(cfg)]
    assert names == ["HB_s0", "Pattern_s0", "HB_s1", "Pattern_s1",
                     "HB_50pct_s0", "Pattern_50pct_s0", "HB_50pct_s1", "Pattern_50pct_s1", "mix50pct_s0"]


def test_end_to_end_report(finished):
    folder, cfg, summary = finished
    out = folder / "out"
    assert summary["complete"] and summary["runs_done"] == 9
    assert summary["dataset"]["frames"] == {"train": 2, "val": 2, "test": 2}
    rep = out / "report"
    text = (rep / "report.md").read_text()
    assert "## Headline" in text and "Pattern→Pattern" in text and "*paper*" in text
    headline = next(line for line in text.splitlines() if line.startswith("ROI RMSE:"))
    assert "; Welch t = " in headline and "nan" not in headline   # two seeds a side: a t to give
    assert "| Pattern→Pattern | Lit |" in text        # the pixels the HD module lights
    assert (rep / "rmse_over_distance.png").is_file() and (rep / "qualitative.png").is_file()
    res = json.loads((rep / "results.json").read_text())
    # the headline is the mean over the seeds' own evaluations
    per_seed = [res["runs"][f"Pattern_s{s}"]["eval"]["Pattern"]["roi"]["rmse"] for s in (0, 1)]
    assert res["headline"]["pattern_roi_rmse"][0] == pytest.approx(np.mean(per_seed))
    assert res["headline"]["pattern_roi_rmse"][1] == pytest.approx(np.std(per_seed, ddof=1))
    # cross-domain rows come from the in-domain models evaluated on the other folder
    hb_on_pattern = [res["runs"][f"HB_s{s}"]["eval"]["Pattern"]["roi"]["rmse"] for s in (0, 1)]
    assert res["table"]["HB->Pattern:roi"]["rmse"][0] == pytest.approx(np.mean(hb_on_pattern))
    # what the network sees: the pattern lights part of the ROI with contrast between its cells
    images = res["dataset"]["images"]
    assert images["HB"]["roi_lit_share"] is None and 0 < images["Pattern"]["roi_lit_share"] <= 1


def test_rerun_trains_nothing(finished):
    folder, cfg, _ = finished
    out = folder / "out"
    stamps = {p: p.stat().st_mtime_ns for p in out.glob("runs/*/*.pt")}
    evals = {p: p.stat().st_mtime_ns for p in out.glob("runs/*/eval_*/result.json")}
    assert len(stamps) == 18 and len(evals) == 18
    again = reproduce(cfg, out, progress=False, log=lambda m: None)
    assert again["complete"]
    assert {p: p.stat().st_mtime_ns for p in out.glob("runs/*/*.pt")} == stamps
    assert {p: p.stat().st_mtime_ns for p in out.glob("runs/*/eval_*/result.json")} == evals


def test_training_length_from_snapshots(finished, tmp_path):
    """A 2-epoch study with snapshot_epochs = [1]: the report's 1-epoch row is the evaluation of each run's
    best_e001.pt, its 2-epoch row that of best.pt; log.csv's ROI curve is averaged over the seeds."""

    folder, _, _ = finished
    shutil.copytree(folder / "out" / "data", tmp_path / "out" / "data")   # same frames: nothing to render
    (tmp_path / "data.toml").write_text(DATA)
    text = REPRO.format(epochs=2).replace("fractions = [0.5]", "fractions = []").replace(
        "hb_shares = [0.5]", "hb_shares = []").replace('workers = 0\n[eval]',
                                                       'workers = 0\nsnapshot_epochs = [1]\ncurve_masks = ["roi"]\n[eval]')
    (tmp_path / "repro.toml").write_text(text)
    cfg = load_config(tmp_path / "repro.toml")
    assert cfg.train["snapshot_epochs"] == [1]
    summary = reproduce(cfg, tmp_path / "out", progress=False, log=lambda m: None)
    table = summary["training_length"]
    assert sorted(table) == [1, 2]
    from led_depth.evaluate import evaluate_checkpoint
    from led_depth.train import snapshot_path
    opts = eval_options(cfg, base_config(cfg, tmp_path / "out" / "data"), False)
    hb1 = [evaluate_checkpoint(snapshot_path(tmp_path / "out" / "runs" / f"HB_s{s}", 1), tmp_path / "out" / "data",
                               "HB", opts=opts)["metrics"]["roi"]["rmse"] for s in (0, 1)]
    assert table[1]["roi"]["hb"][0] == pytest.approx(np.mean(hb1))
    p2 = [summary["runs"][f"Pattern_s{s}"]["eval"]["Pattern"]["roi"]["rmse"] for s in (0, 1)]
    assert table[2]["roi"]["pattern"][0] == pytest.approx(np.mean(p2))
    assert table[2]["roi"]["difference"] == pytest.approx(table[2]["roi"]["pattern"][0] - table[2]["roi"]["hb"][0])
    curve = summary["learning_curves"]["HB"]["roi"]
    assert curve["epoch"] == [1, 2] and curve["n"] == [2, 2]
    report = (tmp_path / "out" / "report" / "report.md").read_text()
    assert "## Training length" in report and (tmp_path / "out" / "report" / "learning_curves.png").is_file()


def test_moved_study_resumes_without_training_and_quiet_is_silent(finished, tmp_path, capfd, monkeypatch):
    import led_depth.train as train_module

    folder, cfg, _ = finished
    old, new = folder / "out", tmp_path / "moved" / "study"
    stamps = {p.relative_to(old): p.stat().st_mtime_ns for p in old.glob("runs/*/*.pt")}
    seen = []
    real_train = train_module.train
    monkeypatch.setattr(train_module, "train", lambda c, *a, **k: seen.append(c.progress) or real_train(c, *a, **k))
    new.parent.mkdir()
    shutil.move(old, new)
    try:
        capfd.readouterr()
        summary = reproduce(cfg, new, progress=False, log=lambda m: None)
        err = capfd.readouterr().err
    finally:
        shutil.move(new, old)
    assert summary["complete"] and seen and not any(seen)   # every run resumed, none with epoch bars
    assert {p.relative_to(old): p.stat().st_mtime_ns for p in old.glob("runs/*/*.pt")} == stamps   # none retrained
    assert "epoch" not in err and "it/s" not in err, err[-500:]


def test_killed_run_resumes_without_retraining(tmp_path):
    cfg_path = _write_configs(tmp_path, epochs=2)
    out = tmp_path / "out"
    cmd = [sys.executable, "-m", "led_depth.cli", "reproduce", str(cfg_path), "--out", str(out), "--quiet"]
    proc = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, start_new_session=True)
    first = out / "runs" / "HB_s0" / "eval_Pattern" / "result.json"
    deadline = time.time() + 240
    while not first.exists() and proc.poll() is None and time.time() < deadline:
        time.sleep(0.2)
    os.killpg(proc.pid, signal.SIGKILL)
    proc.wait()
    assert first.exists(), "the first run did not finish in time"
    done_ck = out / "runs" / "HB_s0" / "last.pt"
    stamp = done_ck.stat().st_mtime_ns
    rc = subprocess.run(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, timeout=600)
    assert rc.returncode == 0, rc.stderr[-2000:]
    assert done_ck.stat().st_mtime_ns == stamp
    assert json.loads((out / "report" / "results.json").read_text())["complete"]


def test_sigterm_while_the_dataset_renders_exits_130(tmp_path):
    """SIGTERM during the dataset stage stops like Ctrl-C: exit 130, one 'interrupted' line, no
    escaped 'KeyboardInterrupt: signal 15' and no frame reported FAILED."""
    cfg_path = _write_configs(tmp_path)
    out = tmp_path / "out"
    cmd = [sys.executable, "-m", "led_depth.cli", "reproduce", str(cfg_path), "--out", str(out), "--quiet"]
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            env={**os.environ, "PYTHONPATH": str(REPO)})
    manifest = out / "data" / "manifest.jsonl"
    deadline = time.time() + 240
    while not (manifest.exists() and manifest.read_text().count("\n") >= 1) and proc.poll() is None:
        assert time.time() < deadline, "no frame finished in time"
        time.sleep(0.05)
    proc.send_signal(signal.SIGTERM)   # the next frame renders now
    _, err = proc.communicate(timeout=120)
    assert proc.returncode == 130, err[-2000:]
    assert err.strip().splitlines()[-1] == "led-depth: interrupted", err[-2000:]
    assert "KeyboardInterrupt" not in err and "FAILED" not in err and "Traceback" not in err, err[-2000:]
    assert not list((out / "data").rglob(".*.tmp*"))


@pytest.mark.parametrize("text, message", [
    ("dataset = 'd.toml'\nseed = [1]\n", "unknown key(s) seed"),
    ("seeds = [0]\n", "'dataset'"),
    ("dataset = 'd.toml'\nseeds = []\n", "at least two seeds"),
    ("dataset = 'd.toml'\nseeds = [-1]\n", "'seeds' values"),
    ("dataset = 'd.toml'\ndomains = ['HB']\n", "'domains'"),
    ("dataset = 'd.toml'\n[train]\nseed = 3\n", "reproduce-managed [train] key(s) seed"),
    ("dataset = 'd.toml'\n[train]\nepochs = 0\n", "must be positive"),
    ("dataset = 'd.toml'\n[eval]\nbins = 3\n", "unknown [eval] key(s) bins"),
])
def test_config_errors_are_one_line(tmp_path, capsys, text, message):
    path = tmp_path / "bad.toml"
    path.write_text(text)
    with pytest.raises(LedDepthError, match=message.replace("[", r"\[").replace("(", r"\(").replace(")", r"\)")):
        load_config(path)
    assert main(["reproduce", str(path), "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and message in err[0]
    assert not (tmp_path / "o").exists()


def test_mean_std_by_hand():
    assert mean_std([1.0, 2.0, 3.0]) == (2.0, 1.0, 3)
    assert mean_std([4.0]) == (4.0, 0.0, 1)
    assert mean_std([])[2] == 0


def test_welch_by_hand():
    """5 +- 1 vs 3 +- 1 over 3 seeds each: se = sqrt(1/3 + 1/3), t = 2 / se = 2.449; +66.7 %."""
    c = compare((5.0, 1.0, 3), (3.0, 1.0, 3))
    assert c["welch_t"] == pytest.approx(2.0 / (2 / 3) ** 0.5) and c["relative_change"] == pytest.approx(2 / 3)
    assert compare((5.0, 0.0, 0), (3.0, 1.0, 3)) == {}


def test_diagnostics_by_hand(tmp_path):
    """ROI pixels lit by on-cells at 3 cd/m^2, off-cells at 1 -> Michelson contrast 0.5."""
    from ledsim.headlight import module_preset, pattern_matrix
    from ledsim.io import write_exr, write_png

    from led_depth.diagnostics import image_statistics
    from led_depth.protocol import Protocol

    h = w = 32
    matrix = pattern_matrix("checker0.5", module_preset("nsdd"))
    yy, xx = np.mgrid[0:h, 0:w]
    u = (10 + xx * 0.37).astype(np.float32)   # module pixel coordinates covering several cells
    v = (8 + yy * 0.21).astype(np.float32)
    on = matrix[np.floor(v).astype(int), np.floor(u).astype(int)] > 0.5
    lum = np.where(on, 3.0, 1.0).astype(np.float32)
    for folder in ("HB", "Pattern"):
        d = tmp_path / folder / "test" / "m"
        write_png(d / "ldr_color" / "0.png", np.full((h, w, 3), 100, np.uint8))
        write_exr(d / "hdr_color" / "0.exr", {"R": lum, "G": lum, "B": lum})
        depth = np.full((h, w), 10.0, np.float32)
        depth[:4] = np.inf
        write_exr(d / "distance_to_image_plane" / "0.exr", {"Y": depth})
        write_exr(d / "headlight_uv" / "0.exr", {"U": u, "V": v, "visible": np.ones((h, w), np.float32)})
        (d / "camera_params").mkdir(parents=True)
        (d / "camera_params" / "0.json").write_text(json.dumps({"hd_module": {"preset": "nsdd"}}))
    (tmp_path / "dataset.json").write_text(json.dumps({"illuminations": {"HB": "hb", "Pattern": "checker0.5"}}))
    stats = image_statistics(tmp_path, "test", Protocol(crop=None, size=None), box=(8, 24, 4, 28))
    p = stats["Pattern"]
    assert p["contrast_hdr"] == pytest.approx(0.5)
    assert p["roi_lit_share"] == 1.0 and p["contrast_input"] == pytest.approx(0.0, abs=1e-6)
    assert p["roi_input"] == pytest.approx(100 / 255) and p["sky_cd_m2"] == pytest.approx(np.median(lum[:4]))
    assert stats["HB"]["contrast_hdr"] is None

import json
import subprocess
import sys

import pytest

from led_depth.cli import main


def _run(argv, capsys):
    try:
        rc = main(argv)
    except SystemExit as e:  # argparse errors
        rc = e.code
    cap = capsys.readouterr()
    return rc, cap.out, cap.err


def test_help_shows_paper_defaults(capsys):
    rc, out, _ = _run(["train", "--help"], capsys)
    assert rc == 0
    flat = " ".join(out.split())
    for s in ("--epochs N training epochs (default: 70)", "(default: 32)", "AdamW learning rate (default: 0.001)",
              "--crop N|HxW|none centre crop: N, HxW or none (default: 640)", "(default: 320)", "(default: 100.0)",
              "(default: bilinear)", "(default: unet)", "mask[165:210, 20:270]"):
        assert s in flat, s


def test_bad_input_is_one_line_exit_2(tmp_path, capsys):
    rc, _, err = _run(["train", str(tmp_path / "missing"), "--quiet"], capsys)
    assert rc == 2 and err.count("\n") == 1 and "not found" in err and "Traceback" not in err
    rc, _, err = _run(["train", str(tmp_path), "--depth-resize", "cubic"], capsys)
    assert rc == 2 and "invalid choice" in err
    rc, _, err = _run(["train", str(tmp_path), "--loss", "depth=l7"], capsys)
    assert rc == 2 and err.count("\n") == 1 and "loss" in err
    rc, _, err = _run(["eval", str(tmp_path / "nope.pt"), str(tmp_path)], capsys)
    assert rc == 2 and "checkpoint not found" in err


def test_mismatched_dataset_subprocess(tmp_path):
    from led_depth.data import write_synthetic
    root = write_synthetic(tmp_path, illuminations=("HB",), splits=("train", "val"), frames=3, size=(16, 16), uv=False)
    (root / "HB" / "train" / "town0" / "distance_to_image_plane" / "1.exr").unlink()
    p = subprocess.run([sys.executable, "-m", "led_depth.cli", "train", str(root), "--illumination", "HB",
                        "--preset", "tiny", "--quiet"], capture_output=True, text=True, timeout=120)
    assert p.returncode == 2
    assert p.stderr.strip().count("\n") == 0 and "Traceback" not in p.stderr
    assert "frame 1" in p.stderr and "distance_to_image_plane/1.exr" in p.stderr


def test_train_then_eval_end_to_end(tiny_root, tmp_path, capsys):
    run = tmp_path / "run"
    rc, out, err = _run(["train", str(tiny_root), "--preset", "tiny", "--epochs", "2", "--out", str(run),
                         "--quiet", "--size", "none", "--batch-size", "2"], capsys)
    assert rc == 0, err
    cfg = json.loads((run / "config.json").read_text())
    assert cfg["epochs"] == 2 and cfg["model"] == "unet_tiny" and cfg["size"] is None and cfg["lr"] == 1e-3
    ev = tmp_path / "eval"
    rc, out, err = _run(["eval", str(run / "best.pt"), str(tiny_root), "--illumination", "HB", "--out", str(ev),
                         "--masks", "roi,oroi,full,lit", "--eval-workers", "0", "--quiet"], capsys)
    assert rc == 0, err
    assert "| ROI |" in out and "| Lit |" in out
    for f in ("metrics.csv", "metrics.md", "metrics.json", "distance.csv", "rmse_over_distance.png", "qualitative.png"):
        assert (ev / f).is_file(), f
    md = (ev / "metrics.md").read_text()
    assert "(Pattern→HB) O-ROI" in md and "RMSE ↓" in md and "δ1 ↑" in md
    assert "**" not in md   # regions of one model do not compete: no "best" in bold
    res = json.loads((ev / "metrics.json").read_text())
    assert res["images"] == 4 and len(res["bins"]) == 10


def test_sweep_fraction(tiny_root, tmp_path, capsys):
    rc, out, err = _run(["sweep", "fraction", str(tiny_root), "--preset", "tiny", "--epochs", "1", "--values",
                         "50%,1", "--out", str(tmp_path), "--quiet", "--eval-workers", "0", "--examples", "0"], capsys)
    assert rc == 0, err
    assert "HB 50 %" in out and "Pattern 100 %" in out
    assert (tmp_path / "fraction" / "rmse_over_training_size.png").is_file()
    assert (tmp_path / "fraction" / "fraction.md").is_file()
    # resumable: a second call trains nothing new and gives the same table
    rc, out2, _ = _run(["sweep", "fraction", str(tiny_root), "--preset", "tiny", "--epochs", "1", "--values",
                        "50%,1", "--out", str(tmp_path), "--quiet", "--eval-workers", "0", "--examples", "0"], capsys)
    assert rc == 0 and out2 == out


@pytest.mark.slow
def test_torchrun_ddp_on_cpu(tiny_root, tmp_path):
    """DistributedDataParallel with 2 gloo processes: one log, one checkpoint, rank 0 prints."""
    import os
    import shutil
    torchrun = shutil.which("torchrun", path=os.path.dirname(sys.executable))
    if torchrun is None:
        pytest.skip("torchrun not installed")
    p = subprocess.run([torchrun, "--standalone", "--nproc_per_node", "2", "-m", "led_depth.cli", "train",
                        str(tiny_root), "--preset", "tiny", "--epochs", "2", "--batch-size", "4", "--quiet",
                        "--out", str(tmp_path)], capture_output=True, text=True, timeout=300)
    assert p.returncode == 0, p.stderr[-2000:]
    assert p.stdout.count("best epoch") == 1 and "(2 processes)" in p.stdout
    from led_depth.train import load_checkpoint
    ck = load_checkpoint(tmp_path / "last.pt")
    assert ck["epoch"] == 2 and len(ck["history"]) == 2


def test_precision_and_layout_flags(capsys):
    from led_depth import cli
    rc, out, _ = _run(["train", "--help"], capsys)
    flat = " ".join(out.split())
    assert rc == 0 and "--precision {auto,fp32,bf16}" in flat and "--channels-last, --no-channels-last" in flat
    rc, _, err = _run(["train", "ROOT", "--precision", "fp16"], capsys)
    assert rc == 2 and "invalid choice" in err and "Traceback" not in err

    def config(*opts):
        argv = ["train", "ROOT", *opts]
        return cli._config(cli.build_parser().parse_args(argv), argv)
    cfg = config("--precision", "bf16", "--channels-last")
    assert (cfg.precision, cfg.channels_last) == ("bf16", True)
    cfg = config("--preset", "cpu", "--no-channels-last")
    assert (cfg.precision, cfg.channels_last) == ("auto", False)
    assert config().precision == "auto"
    assert config("--preset", "cpu", "--channels-last").channels_last and not config("--preset", "cpu").channels_last

"""Every script in examples/ runs (tiny sizes, in a subprocess, as a user would run it) and makes what
its docstring promises, checked by value where physics says what to expect."""
import csv
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from ledsim.io import read_png

REPO = Path(__file__).resolve().parents[1]
EXAMPLES = REPO / "examples"


def run_example(name: str, out: Path) -> str:
    env = {**os.environ, "PYTHONPATH": f"{REPO}{os.pathsep}{os.environ.get('PYTHONPATH', '')}"}
    proc = subprocess.run([sys.executable, str(EXAMPLES / name), "--out", str(out), "--tiny"], env=env,
                          capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr[-2000:]
    return proc.stdout


def test_every_example_is_tested():
    assert sorted(p.name for p in EXAMPLES.glob("*.py")) == sorted(
        ["render_and_plot.py", "pattern_study.py", "dataset_and_dataloader.py", "custom_pattern.py"])


def test_render_and_plot(tmp_path):
    out_text = run_example("render_and_plot.py", tmp_path)
    plot = read_png(tmp_path / "plot.png")
    assert plot.ndim == 3 and plot.shape[1] > plot.shape[0]
    assert (tmp_path / "render" / "checker0.5" / "hdr_color.exr").is_file()
    assert "mean luminance checker0.5" in out_text


def test_pattern_study(tmp_path):
    run_example("pattern_study.py", tmp_path)
    with open(tmp_path / "patterns.csv") as f:
        rows = {r["illumination"]: r for r in csv.DictReader(f)}
    assert list(rows) == ["checker0.5", "checker1.0", "hlines0.5", "full", "hb"]
    full = float(rows["full"]["roi_mean_cd_m2"])
    for spec in ("checker0.5", "checker1.0"):
        # half the module's pixels are on: about half the full module's luminance in its ROI
        assert float(rows[spec]["roi_mean_cd_m2"]) == pytest.approx(full / 2, rel=0.15)
    # the lens blurs small cells more: the 1 deg checker keeps more contrast than the 0.5 deg one
    assert float(rows["checker1.0"]["contrast"]) > float(rows["checker0.5"]["contrast"]) > 0.05


def test_custom_pattern(tmp_path):
    out_text = run_example("custom_pattern.py", tmp_path)
    matrix = read_png(tmp_path / "pattern.png")
    assert matrix.shape == (28, 132) and set(np.unique(matrix)) == {0, 255}
    on, off = (float(t.split()[0]) for t in out_text.split("is on ")[1].split(", off "))
    assert on > 3 * off     # the module pixels that are off light the wall only through blur and stray light


def test_dataset_and_dataloader(tmp_path):
    out_text = run_example("dataset_and_dataloader.py", tmp_path)
    assert "2/2 frames done" in out_text
    shapes = {line.split()[0]: line.split(maxsplit=1)[1] for line in out_text.splitlines() if line.startswith(
        ("image ", "normals", "semantics", "K ", "pair_image"))}
    assert shapes["pair_image"].startswith("(2, 3, 36, 64)") and shapes["K"].startswith("(2, 3, 3)")
    # the wall's distance per frame is drawn in [5, 40] m
    lo, hi = (float(v) for v in out_text.split("depth in the batch ")[1].split(" m")[0].split("-"))
    assert 5.0 <= lo <= hi <= 40.0

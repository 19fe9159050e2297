"""led-depth reproduce refuses a bad config as a whole before the first run (one line, exit 2,
nothing written) and an --out that cannot be a folder (a moved study: test_reproduce.py)."""
from pathlib import Path

import pytest

from led_depth.cli import main
from led_depth.errors import LedDepthError
from led_depth.reproduce_config import load_config

from test_reproduce import DATA


def one_line_exit_2(path: Path, tmp_path: Path, capsys, message: str) -> None:
    with pytest.raises(LedDepthError) as exc:
        load_config(path)
    assert message in str(exc.value)
    assert main(["reproduce", str(path), "--out", str(tmp_path / "o"), "--quiet"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and message in err[0], err
    assert not (tmp_path / "o").exists()


@pytest.mark.parametrize("line, message", [
    ('bin_size = "ten"', "[eval].bin_size must be a number from 0.1 to"),
    ("bin_size = nan", "[eval].bin_size must be a number from 0.1 to"),
    ("bin_size = 1e-9", "[eval].bin_size must be a number from 0.1 to"),   # 1e11 bins: a hang before
    ("bin_size = 1e9", "[eval].bin_size must be a number from 0.1 to"),
    ("batch_size = 0", "[eval].batch_size must be at least 1"),
    ("batch_size = 2.5", "[eval].batch_size must be a whole number"),
    ("workers = -1", "[eval].workers must be at least 0"),
    ('masks = ["nope"]', "[eval] unknown mask 'nope'"),
    ('masks = "roi"', "[eval].masks must be a list of mask names"),
    ("masks = []", "[eval].masks must be a list of mask names"),
    ('reduction = "median"', "[eval] reduction must be 'pooled' or 'batch'"),
    ("examples = -1", "[eval].examples must be at least 0"),
])
def test_every_eval_key_is_checked_before_any_run(tmp_path, capsys, line, message):
    path = tmp_path / "bad.toml"
    path.write_text(f"dataset = 'data.toml'\n[eval]\n{line}\n")
    one_line_exit_2(path, tmp_path, capsys, message)


@pytest.mark.parametrize("line, message", [
    ("seeds = [0, 0]", "'seeds' must not repeat a value"),
    ("seeds = [3]", "'seeds' must name at least two seeds"),
    ("fractions = [0.0]", "'fractions' must lie in (0, 1]"),
    ("fractions = [0.5, 0.5]", "'fractions' must not repeat a value"),
    ("mix_seeds = [1, 1]", "'mix_seeds' must not repeat a value"),
    ("hb_shares = [0.2, 0.2]", "'hb_shares' must not repeat a value"),
    ('domains = ["HB", "Nope"]', "'domains' Nope not in the dataset's [illuminations] (HB, Pattern)"),
])
def test_top_level_lists_and_domains_checked_before_any_run(tmp_path, capsys, line, message):
    (tmp_path / "data.toml").write_text(DATA)
    path = tmp_path / "bad.toml"
    path.write_text(f"dataset = 'data.toml'\n{line}\n")
    one_line_exit_2(path, tmp_path, capsys, message)


@pytest.mark.parametrize("sub", ["", "sub"])
def test_out_that_cannot_be_a_folder_is_one_line(tmp_path, capsys, sub):
    (tmp_path / "data.toml").write_text(DATA)
    path = tmp_path / "ok.toml"
    path.write_text("dataset = 'data.toml'\n")
    afile = tmp_path / "afile"
    afile.write_text("mine\n")
    out = afile / sub if sub else afile
    assert main(["reproduce", str(path), "--out", str(out), "--quiet"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and str(out) in err[0] and ("is a file" in err[0] or "cannot create" in err[0]), err
    assert afile.read_text() == "mine\n"

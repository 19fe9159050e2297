"""Same seed, same bytes across refactors: every output file of three tiny runs against hashes
recorded before a change (tests/data/golden.json).

The three runs: `ledsim render` of scenes/wall.xml under a checker pattern and the high beams,
a two-frame procedural `ledsim dataset generate`, and `ledsim scene generate` (XML, PLY, labels).
The dataset's lock file is left out and its
manifest is hashed without each frame's "stats" (wall-clock times, worker pid). The scalar variant is used: scalar and LLVM ray-triangle code may differ on grazing rays.

Re-record (only for a change meant to alter outputs):
  PYTHONPATH=. python tests/test_golden.py --record
"""
from __future__ import annotations

import hashlib
import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

sys.path.insert(0, str(Path(__file__).resolve().parent))
from ledsim_testing import PHOTOMETRY, REPO, SCENES, write_rig  # noqa: E402

GOLDEN = Path(__file__).resolve().parent / "data" / "golden.json"
NOT_HASHED = {".ledsim-dataset.lock"}

DATASET_TOML = """\
name = "golden"
seed = 0
frames_per_map = 1
width = 32
height = 18
spp = 1
max_depth = 3
rig = "nsdd"
[illuminations]
HB = "hb"
Pattern = "checker0.5"
[[maps]]
name = "urban_grid"
split = "train"
map = "urban_grid"
[[maps]]
name = "rural"
split = "val"
map = "rural"
"""


def _ledsim(*args, cwd: Path) -> None:
    env = dict(os.environ, PYTHONPATH=str(REPO))
    proc = subprocess.run([sys.executable, "-m", "ledsim", *map(str, args)], cwd=cwd, env=env,
                          capture_output=True, text=True, timeout=600)
    assert proc.returncode == 0, proc.stderr


def _content(path: Path) -> bytes:
    if path.name != "manifest.jsonl":
        return path.read_bytes()
    lines = [{k: v for k, v in json.loads(line).items() if k != "stats"} for line in path.read_text().splitlines()]
    return "\n".join(json.dumps(d, sort_keys=True) for d in sorted(lines, key=lambda d: d["frame"])).encode()


def _hashes(root: Path) -> dict[str, str]:
    return {p.relative_to(root).as_posix(): hashlib.sha256(_content(p)).hexdigest()
            for p in sorted(root.rglob("*")) if p.is_file() and p.name not in NOT_HASHED}


def produce(work: Path) -> dict[str, dict[str, str]]:
    """Run the three commands in ``work``; the sha256 of every output file, per run."""
    lamp = str(PHOTOMETRY / "high_beam_r112.ies")
    rig = write_rig(work / "rig.toml", width=32, height=18,
                    lamps={"high_beam_left": (lamp, (1.5, 0.7, -0.7)), "high_beam_right": (lamp, (1.5, -0.7, -0.7))})
    _ledsim("render", SCENES / "wall.xml", "--pattern", "checker0.5", "--pattern", "hb", "--spp", "2",
            "--rig", rig, "--variant", "scalar_rgb", "--exposure", "5", "--no-preview", "--quiet", "--out", work / "render",
            cwd=work)   # the rig's fixed white point: the bytes recorded before --exposure auto became the default
    (work / "ds.toml").write_text(DATASET_TOML)
    _ledsim("dataset", "generate", work / "ds.toml", "--out", work / "dataset", "--variant", "scalar_rgb",
            "--workers", "1", "--no-progress", cwd=work)
    _ledsim("scene", "generate", "urban_grid", "--seed", "3", "--index", "1", "--out", work / "scene", cwd=work)
    return {run: _hashes(work / run) for run in ("render", "dataset", "scene")}


@pytest.fixture(scope="module")
def produced(tmp_path_factory):
    return produce(tmp_path_factory.mktemp("golden"))


@pytest.mark.parametrize("run", ["render", "dataset", "scene"])
def test_outputs_match_recorded_hashes(produced, run):
    expected = json.loads(GOLDEN.read_text())[run]
    got = produced[run]
    assert sorted(got) == sorted(expected), "the set of output files changed"
    changed = [name for name in expected if got[name] != expected[name]]
    assert not changed, f"{len(changed)} output files changed bytes, e.g. {changed[:5]}"


if __name__ == "__main__" and sys.argv[1:] == ["--record"]:
    import tempfile

    with tempfile.TemporaryDirectory() as tmp:
        GOLDEN.parent.mkdir(exist_ok=True)
        GOLDEN.write_text(json.dumps(produce(Path(tmp)), indent=1, sort_keys=True) + "\n")
    print(f"recorded {GOLDEN}")

"""ledsim dataset: layout, loader pairing, determinism, kill -9 + resume, verify, bad configs, Ray.

Tiny frames (64x36, 2 spp, 2 maps x 3 frames). One reference dataset is made once per session
(1 worker, uninterrupted) and every other run is compared with it byte for byte.
"""
from __future__ import annotations

import json
import os
import re
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

REPO = Path(__file__).resolve().parents[1]
SCENES = REPO / "scenes"
PY = sys.executable

CONFIG = f"""
name = "test"
seed = 7
frames_per_map = 3
width = 64
height = 36
spp = 2
ambient_lux = 0.5

[illuminations]
HB = "hb"
Pattern = "checker0.5"

[[maps]]
name = "wall"
split = "train"
scene = "{SCENES / 'wall.xml'}"
[maps.vary]
distance = [5.0, 30.0]

[[maps]]
name = "road"
split = "test"
scene = "{SCENES / 'flat_road.xml'}"
[maps.vary]
reflectance = [0.05, 0.15]
"""

CLI = """
import sys
def main():
    from ledsim.cli_base import Parser as _Parser
    import ledsim.dataset.cli as dc
    from ledsim.errors import LedsimError
    p = _Parser(prog="ledsim")
    dc.register(p.add_subparsers(dest="command", parser_class=_Parser))
    args = p.parse_args(sys.argv[1:])
    try:
        return int(args.func(args) or 0)
    except LedsimError as exc:
        print(f"ledsim: error: {exc}", file=sys.stderr)
        return exc.exit_code
if __name__ == "__main__":
    sys.exit(main())
"""


def cli_main(argv) -> int:
    """The dataset sub-commands exactly as ``ledsim`` dispatches them (in this process)."""
    from ledsim.cli_base import Parser as _Parser
    import ledsim.dataset.cli as dc
    from ledsim.errors import LedsimError

    p = _Parser(prog="ledsim")
    dc.register(p.add_subparsers(dest="command", parser_class=_Parser))
    args = p.parse_args(argv)
    try:
        return int(args.func(args) or 0)
    except LedsimError as exc:
        print(f"ledsim: error: {exc}", file=sys.stderr)
        return exc.exit_code


@pytest.fixture(scope="session")
def workdir(tmp_path_factory):
    d = tmp_path_factory.mktemp("dataset")
    (d / "cfg.toml").write_text(CONFIG)
    (d / "cli.py").write_text(CLI)
    return d


def run_cli(workdir, *args, env=None, **kw):
    e = dict(os.environ)
    e.update(env or {})
    return subprocess.Popen([PY, str(workdir / "cli.py"), *map(str, args)], cwd=REPO, env=e,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, **kw)


def tree(root: Path) -> dict[str, bytes]:
    """Every file's bytes, except the manifest (the one file with timings)."""
    return {p.relative_to(root).as_posix(): p.read_bytes() for p in sorted(root.rglob("*"))
            if p.is_file() and p.name != "manifest.jsonl"}


def assert_same_dataset(a: Path, b: Path):
    ta, tb = tree(a), tree(b)
    assert sorted(ta) == sorted(tb), set(ta) ^ set(tb)
    diff = [k for k in ta if ta[k] != tb[k]]
    assert not diff, diff
    ma = {r["frame"]: r["files"] for r in map(json.loads, (a / "manifest.jsonl").read_text().splitlines())}
    mb = {r["frame"]: r["files"] for r in map(json.loads, (b / "manifest.jsonl").read_text().splitlines())}
    assert ma == mb


@pytest.fixture(scope="session")
def reference(workdir):
    from ledsim.dataset import generate, load_config

    root = workdir / "ref"
    summary = generate(load_config(workdir / "cfg.toml"), root, workers=1, progress=False, log=lambda m: None)
    assert summary.complete and summary.made == 6 and not summary.failed
    return root


# -- layout ----------------------------------------------------------------------------------------
def natsorted(paths):
    return sorted(paths, key=lambda p: [int(t) if t.isdigit() else t for t in re.split(r"(\d+)", p.name)])


def test_official_loader_pairing_rule(reference):
    """The LED loader: per map folder, natsort ldr_color/*.png and distance_to_image_plane/*.exr
    separately, pair by position; EXR channel Y. Both illuminations hold the same frames."""
    import OpenEXR
    from PIL import Image

    stems = {}
    for ill in ("HB", "Pattern"):
        for split in ("train", "test"):
            maps = sorted((reference / ill / split).iterdir())
            assert [m.name for m in maps] == (["wall"] if split == "train" else ["road"])
            for m in maps:
                imgs = natsorted((m / "ldr_color").glob("*.png"))
                deps = natsorted((m / "distance_to_image_plane").glob("*.exr"))
                assert len(imgs) == len(deps) == 3
                assert [p.stem for p in imgs] == [p.stem for p in deps] == ["0", "1", "2"]
                for img, dep in zip(imgs, deps):
                    rgb = np.asarray(Image.open(img).convert("RGB"))
                    assert rgb.shape == (36, 64, 3) and rgb.dtype == np.uint8
                    with OpenEXR.File(str(dep), separate_channels=True) as f:
                        chans = f.channels()
                        assert list(chans) == ["Y"]
                        y = np.asarray(chans["Y"].pixels)
                    assert y.shape == (36, 64) and y.dtype == np.float32
                stems[(ill, split, m.name)] = [p.stem for p in imgs]
                for mod in ("distance_to_camera", "normals", "semantic_segmentation", "instance_segmentation",
                            "bounding_box_2d_tight", "bounding_box_2d_loose", "bounding_box_3d", "occlusion",
                            "camera_params", "hdr_color", "headlight_uv"):
                    assert sorted(p.stem for p in (m / mod).iterdir()) == ["0", "1", "2"], mod
    assert stems[("HB", "train", "wall")] == stems[("Pattern", "train", "wall")]


def test_ground_truth_hard_linked_images_differ(reference):
    a = reference / "HB/train/wall"
    b = reference / "Pattern/train/wall"
    for mod in ("distance_to_image_plane", "normals", "semantic_segmentation", "camera_params", "headlight_uv"):
        pa, pb = next((a / mod).iterdir()), None
        pb = b / mod / pa.name
        assert os.path.samefile(pa, pb), mod
    assert not os.path.samefile(a / "ldr_color/0.png", b / "ldr_color/0.png")
    assert (a / "ldr_color/0.png").read_bytes() != (b / "ldr_color/0.png").read_bytes()
    # frames differ from each other (per-frame seed and scene draws)
    assert (a / "distance_to_image_plane/0.exr").read_bytes() != (a / "distance_to_image_plane/1.exr").read_bytes()


def test_depth_matches_scene_and_camera_params_are_stable(reference):
    from ledsim.io import read_exr

    for k in range(3):
        cam = json.loads((reference / f"HB/train/wall/camera_params/{k}.json").read_text())
        dist = float(cam["scene"]["params"]["distance"])
        assert 5 <= dist <= 30
        d = read_exr(reference / f"HB/train/wall/distance_to_image_plane/{k}.exr")["Y"]
        assert np.allclose(d, dist, rtol=1e-4)   # wall at x = distance, camera at x = 0 looking +x
        assert cam["frame"]["index"] == k and cam["width"] == 64
        text = json.dumps(cam)
        assert str(reference) not in text and str(REPO) not in text and "/tmp" not in text   # no absolute paths
        assert cam["lamps"]["high_beam_left"]["photometry"] == "high_beam_r112.ies"


def test_manifest_records(reference):
    from ledsim.io.files import file_digest

    recs = [json.loads(x) for x in (reference / "manifest.jsonl").read_text().splitlines()]
    assert [r["frame"] for r in recs] == [f"train/wall/{k}" for k in range(3)] + [f"test/road/{k}" for k in range(3)]
    for r in recs:
        assert len(r["files"]) == 2 * 14   # 11 ground-truth modalities + ldr_color, hdr_color, glare
        for rel, info in r["files"].items():
            assert file_digest(reference / rel) == (info["sha256"], info["bytes"])
        assert set(r["stats"]["render_s"]) == {"HB", "Pattern"}
    assert len({r["seed"] for r in recs}) == 6


def test_frame_seed_deterministic():
    from ledsim.dataset import frame_seed

    assert frame_seed(0, "town01", 5) == frame_seed(0, "town01", 5)
    assert len({frame_seed(s, m, k) for s in (0, 1) for m in ("a", "b") for k in range(50)}) == 200
    assert all(0 <= frame_seed(3, "x", k) < 2**31 for k in range(100))


# -- determinism and resume ----------------------------------------------------------------------
def test_two_workers_identical(reference, workdir):
    from ledsim.dataset import generate, load_config

    root = workdir / "two"
    s = generate(load_config(workdir / "cfg.toml"), root, workers=2, progress=False, log=lambda m: None)
    assert s.complete and s.made == 6
    pids = {json.loads(x)["stats"]["pid"] for x in (root / "manifest.jsonl").read_text().splitlines()}
    assert len(pids) == 2 and os.getpid() not in pids   # really two worker processes
    assert_same_dataset(reference, root)


@pytest.mark.slow
def test_workers_past_the_memory_budget_are_replaced(reference, workdir, monkeypatch):
    """A budget every worker exceeds: after the first frame the pool takes no new frame, finishes the
    four in flight, and is replaced whole; the last two frames come from new processes, and the
    dataset is the same."""
    from ledsim.dataset import generate, load_config, recycling

    monkeypatch.setattr(recycling, "RSS_BUDGET_MB", 1.0)
    root = workdir / "recycled"
    s = generate(load_config(workdir / "cfg.toml"), root, workers=2, progress=False, log=lambda m: None)
    assert s.complete and s.made == 6
    records = [json.loads(x) for x in (root / "manifest.jsonl").read_text().splitlines()]
    first, last = {r["stats"]["pid"] for r in records[:4]}, {r["stats"]["pid"] for r in records[4:]}
    assert all(r["stats"]["rss_mb"] > 1.0 for r in records) and not first & last
    assert_same_dataset(reference, root)


def _wait_lines(path: Path, n: int, proc, timeout=120):
    t0 = time.time()
    while time.time() - t0 < timeout:
        if path.exists() and path.read_text().count("\n") >= n:
            return
        assert proc.poll() is None, proc.communicate()
        time.sleep(0.02)
    raise AssertionError("generation too slow")


def test_sigkill_mid_run_then_resume(reference, workdir):
    root = workdir / "killed"
    proc = run_cli(workdir, "dataset", "generate", workdir / "cfg.toml", "--out", root, "--workers", "1",
                   "--no-progress")
    _wait_lines(root / "manifest.jsonl", 2, proc)
    proc.send_signal(signal.SIGKILL)
    proc.wait()
    assert proc.returncode == -signal.SIGKILL
    done = (root / "manifest.jsonl").read_text().count("\n")
    assert 2 <= done < 6, "the kill came too late to test anything"
    r = run_cli(workdir, "dataset", "generate", workdir / "cfg.toml", "--out", root, "--no-progress")
    out, err = r.communicate(timeout=300)
    assert r.returncode == 0, err
    m = re.search(r"\((\d+) made now, (\d+) already there", err)
    assert m and int(m.group(2)) == done and int(m.group(1)) == 6 - done, err   # finished frames not redone
    assert_same_dataset(reference, root)


def test_kill_inside_a_frame_leaves_no_corrupt_file(reference, workdir):
    """SIGKILL after a frame's ground truth is written but before its images: resume redoes it."""
    root = workdir / "killed_inside"
    proc = run_cli(workdir, "dataset", "generate", workdir / "cfg.toml", "--out", root, "--workers", "1",
                   "--no-progress", env={"LEDSIM_DATASET_FAULT": "train/wall/1=kill@files"})
    proc.communicate(timeout=300)
    assert proc.returncode == -signal.SIGKILL
    assert (root / "HB/train/wall/distance_to_image_plane/1.exr").exists()   # half a frame on disk
    assert not (root / "HB/train/wall/ldr_color/1.png").exists()
    # plant what a kill during a write leaves behind: a temporary file and a cut manifest line
    (root / "HB/train/wall/ldr_color/.1.abc123.tmp.png").write_bytes(b"\x89PNG half")
    with open(root / "manifest.jsonl", "a") as fh:
        fh.write('{"frame": "train/wall/1", "fil')
    from ledsim.dataset import verify

    problems, _ = verify(root)
    assert any("stray temporary" in p for p in problems) and any("damaged" in p for p in problems)
    assert cli_main(["dataset", "generate", str(workdir / "cfg.toml"), "--out", str(root), "--no-progress"]) == 0
    assert_same_dataset(reference, root)
    assert verify(root) == ([], 6)


def test_failing_frame_reported_and_finished_frames_kept(reference, workdir, monkeypatch, capsys):
    from ledsim.dataset import generate, load_config

    root = workdir / "faulty"
    cfg = load_config(workdir / "cfg.toml")
    monkeypatch.setenv("LEDSIM_DATASET_FAULT", "train/wall/1=raise,test/road/1=ENOSPC")
    s = generate(cfg, root, workers=1, progress=False, log=lambda m: None)
    failed = dict(s.failed)
    assert "train/wall/1" in failed and "injected failure" in failed["train/wall/1"]
    assert "test/road/1" in failed and "No space left" in failed["test/road/1"]
    assert s.made == 3 and not s.complete     # disk full stops the run: test/road/2 not tried
    assert "train/wall/1" in s.text() and "test/road/1" in s.text()
    monkeypatch.delenv("LEDSIM_DATASET_FAULT")
    s2 = generate(cfg, root, workers=1, progress=False, log=lambda m: None)
    assert s2.done_before == 3 and s2.made == 3 and s2.complete
    assert_same_dataset(reference, root)


def test_resume_refuses_another_config(reference, workdir, capsys):
    other = workdir / "other.toml"
    other.write_text(CONFIG.replace("spp = 2", "spp = 3"))
    before = tree(reference)
    assert cli_main(["dataset", "generate", str(other), "--out", str(reference), "--no-progress"]) == 2
    assert "different config" in capsys.readouterr().err
    assert tree(reference) == before


# -- verify ------------------------------------------------------------------------------------------
def test_verify_catches_deleted_truncated_and_extra(reference, workdir, capsys):
    root = workdir / "broken"
    shutil.copytree(reference, root)
    assert cli_main(["dataset", "verify", str(root)]) == 0
    (root / "HB/train/wall/ldr_color/1.png").unlink()
    p = root / "Pattern/test/road/hdr_color/2.exr"
    p.write_bytes(p.read_bytes()[:100])
    (root / "HB/test/road/normals/7.exr").write_bytes(b"extra")
    q = root / "Pattern/train/wall/ldr_color/0.png"
    data = bytearray(q.read_bytes())
    data[-20] ^= 0xFF                     # same size, other bytes
    q.write_bytes(bytes(data))
    capsys.readouterr()
    assert cli_main(["dataset", "verify", str(root)]) == 1
    out = capsys.readouterr().out
    assert "HB/train/wall/ldr_color/1.png missing" in out
    assert "HB/train/wall: 2 ldr_color vs 3 distance_to_image_plane" in out
    assert "Pattern/test/road/hdr_color/2.exr has 100 bytes" in out
    assert "HB/test/road/normals/7.exr: orphan file" in out
    assert "Pattern/train/wall/ldr_color/0.png checksum mismatch" in out
    assert "HB and Pattern hold different frames" in out or "Pattern and HB hold different frames" in out


# -- bad configs ---------------------------------------------------------------------------------------
BAD = {
    "unknown_map": ("[[maps]]\nname = \"x\"\nsplit = \"train\"\nscene = \"{wall}\"\n"
                    "[[maps]]\nname = \"y\"\nsplit = \"train\"\nmap = \"no_such_town\"\n",
                    ("unknown map 'no_such_town'", "procedural maps need ledsim.scenes")),
    "negative_frames": ("frames_per_map = -1\n[[maps]]\nname = \"x\"\nsplit = \"train\"\nscene = \"{wall}\"\n",
                        "frames_per_map must be at least 0"),
    "unknown_pattern": ("[illuminations]\nHB = \"hb\"\nPattern = \"zigzag0.5\"\n"
                        "[[maps]]\nname = \"x\"\nsplit = \"train\"\nscene = \"{wall}\"\n", "unknown pattern"),
    "needs_dmd": ("[illuminations]\nP = \"checker0.25\"\n[[maps]]\nname = \"x\"\nsplit = \"train\"\nscene = \"{wall}\"\n",
                  "dmd"),
    "malformed": ("frames_per_map = = 3\n", "malformed TOML"),
    "bad_split": ("[[maps]]\nname = \"x\"\nsplit = \"training\"\nscene = \"{wall}\"\n", "split must be one of"),
    "zero_spp": ("spp = 0\n[[maps]]\nname = \"x\"\nsplit = \"train\"\nscene = \"{wall}\"\n", "spp must be at least 1"),
    "bad_sampler": ("sampler = \"sobol\"\n[[maps]]\nname = \"x\"\nsplit = \"train\"\nscene = \"{wall}\"\n",
                    "unknown sampler 'sobol'"),
    "bad_light_groups": ("light_groups = 1\n[[maps]]\nname = \"x\"\nsplit = \"train\"\nscene = \"{wall}\"\n",
                         "light_groups must be true or false"),
    "zero_ego_spp": ("ego_spp = 0\n[[maps]]\nname = \"x\"\nsplit = \"train\"\nscene = \"{wall}\"\n",
                     "ego_spp must be at least 1"),
    "missing_scene": ("[[maps]]\nname = \"x\"\nsplit = \"train\"\nscene = \"nope.xml\"\n", "file not found"),
    "typo_key": ("frame_per_map = 3\n[[maps]]\nname = \"x\"\nsplit = \"train\"\nscene = \"{wall}\"\n", "unknown key"),
}


@pytest.mark.parametrize("case", sorted(BAD))
def test_bad_config_one_line_error_writes_nothing(case, tmp_path, capsys):
    text, expect = BAD[case]
    cfg = tmp_path / "bad.toml"
    cfg.write_text(text.replace("{wall}", str(SCENES / "wall.xml")))
    out = tmp_path / "out"
    assert cli_main(["dataset", "generate", str(cfg), "--out", str(out), "--no-progress"]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and err.startswith("ledsim: error: ") and "Traceback" not in err, err
    assert any(e in err for e in ((expect,) if isinstance(expect, str) else expect)), err
    assert not out.exists()


def test_bad_cli_values(tmp_path, capsys, workdir):
    out = tmp_path / "o"
    assert cli_main(["dataset", "generate", str(workdir / "cfg.toml"), "--out", str(out), "--workers", "0"]) == 2
    assert cli_main(["dataset", "generate", str(tmp_path / "none.toml"), "--out", str(out)]) == 2
    err = capsys.readouterr().err.splitlines()
    assert len(err) == 2 and "--workers must be at least 1" in err[0] and "not found" in err[1]
    assert not out.exists()


def test_ray_missing_gives_install_hint(monkeypatch, workdir, tmp_path, capsys):
    import builtins

    real = builtins.__import__

    def no_ray(name, *a, **k):
        if name == "ray" or name.startswith("ray."):
            raise ImportError("no ray")
        return real(name, *a, **k)

    monkeypatch.setattr(builtins, "__import__", no_ray)
    out = tmp_path / "o"
    assert cli_main(["dataset", "generate", str(workdir / "cfg.toml"), "--out", str(out), "--executor", "ray"]) == 2
    err = capsys.readouterr().err
    assert "pip install 'ledsim[ray]'" in err and err.count("\n") == 1
    assert not out.exists()


# -- stats, preview, export ------------------------------------------------------------------------------
def test_stats_preview_export(reference, workdir, capsys):
    import tarfile

    from PIL import Image

    assert cli_main(["dataset", "stats", str(reference), "--json"]) == 0
    st = json.loads(capsys.readouterr().out)
    assert st["frames"] == 6 and st["counts"]["Pattern"]["train"]["wall"] == 3
    assert st["classes"]["wall"] > 0.4 and st["classes"]["road"] > 0.2 and st["depth_m"]["sky_fraction"] > 0.1
    assert st["luminance_cd_m2"]["HB"]["mean"] > 0 and st["luminance_cd_m2"]["Pattern"]["mean"] > 0
    sheet = workdir / "sheet.png"
    assert cli_main(["dataset", "preview", str(reference), "--out", str(sheet), "--frames", "4"]) == 0
    im = np.asarray(Image.open(sheet))
    # two illuminations + depth per row, 320-px tiles, with column titles, row labels and a depth bar
    assert 0.9 * 3 * 320 <= im.shape[1] <= 1.3 * 3 * 320 and im.shape[0] >= 0.9 * 4 * 180 and im.std() > 0
    out = workdir / "wds"
    assert cli_main(["dataset", "export", str(reference), "--format", "webdataset", "--out", str(out),
                     "--shard-size", "2"]) == 0
    shards = sorted(out.rglob("*.tar"))
    assert [s.relative_to(out).as_posix() for s in shards] == [
        "test/shard-000000.tar", "test/shard-000001.tar", "train/shard-000000.tar", "train/shard-000001.tar"]
    with tarfile.open(out / "train/shard-000000.tar") as t:
        names = t.getnames()
        assert "wall-000000.HB.ldr_color.png" in names and "wall-000001.distance_to_image_plane.exr" in names
        assert t.extractfile("wall-000000.HB.ldr_color.png").read() == \
            (reference / "HB/train/wall/ldr_color/0.png").read_bytes()
    first = (out / "train/shard-000000.tar").read_bytes()
    assert cli_main(["dataset", "export", str(reference), "--out", str(out), "--shard-size", "2"]) == 0
    assert (out / "train/shard-000000.tar").read_bytes() == first   # deterministic shards


# -- Ray -----------------------------------------------------------------------------------------------
def test_ray_executor_local_instance(reference, workdir):
    pytest.importorskip("ray")
    from ledsim.dataset import generate, load_config

    root = workdir / "ray"
    s = generate(load_config(workdir / "cfg.toml"), root, executor="ray", workers=2, threads=1, progress=False,
                 log=lambda m: None)
    assert s.complete and s.made == 6, s.text()
    assert_same_dataset(reference, root)


# -- shipped configs and procedural maps -----------------------------------------------------------------
@pytest.mark.parametrize("name", ["default", "nsdd", "fixed_scenes"])
def test_shipped_configs_parse(name):
    from ledsim.dataset import load_config

    cfg = load_config(REPO / "configs" / f"{name}.toml")
    assert list(cfg.illuminations.items())[:2] == [("HB", "hb"), ("Pattern", "checker0.5")]
    if name == "nsdd":
        assert (cfg.width, cfg.height) == (1920, 1080)
        assert [m.split for m in cfg.maps].count("train") == 3 and len(cfg.maps) == 5
        assert all(m.frames == 4999 for m in cfg.maps) and cfg.total_frames == 5 * 4999


def test_procedural_map_frame(tmp_path):
    pytest.importorskip("ledsim.scenes.frame")
    from ledsim.dataset import generate, load_config, verify

    cfg = tmp_path / "p.toml"
    cfg.write_text('seed = 3\nframes_per_map = 1\nwidth = 64\nheight = 36\nspp = 1\n'
                   '[[maps]]\nname = "hw"\nsplit = "val"\nmap = "highway"\n')
    root = tmp_path / "ds"
    s = generate(load_config(cfg), root, workers=1, progress=False, log=lambda m: None)
    assert s.complete, s.text()
    assert verify(root) == ([], 1)
    cam = json.loads((root / "HB/val/hw/camera_params/0.json").read_text())
    assert cam["scene"]["label"] == "map:highway#0" and "ledsim-dataset-scenes" not in json.dumps(cam)
    occ = json.loads((root / "Pattern/val/hw/occlusion/0.json").read_text())
    assert "data" in occ   # ledsim.scenes.annotations, not the fallback
    from ledsim.io import read_png

    assert len(np.unique(read_png(root / "HB/val/hw/semantic_segmentation/0.png"))) >= 3


def test_procedural_frame_is_never_written_or_read_as_scene_files(tmp_path, monkeypatch):
    """A procedural frame goes to the renderer in memory: no XML / PLY / labels file is written
    or read for it (the writers and readers of scene files refuse, and none appears on disk)."""
    pytest.importorskip("ledsim.scenes.frame")
    import tempfile

    import mitsuba as mi

    import ledsim.scenes.export as export
    import ledsim.scenes.spec as spec
    import ledsim.semantics as semantics
    from ledsim.dataset import FrameWorker, load_config, plan

    def refuse(*args, **kwargs):
        raise AssertionError("scene file written or read")

    for module, name in ((export, "write_frame"), (export, "_replace_write"), (semantics, "read_sidecar"),
                         (spec, "read_sidecar"), (mi, "load_file")):
        monkeypatch.setattr(module, name, refuse)
    monkeypatch.setattr(tempfile, "tempdir", str(tmp_path))   # where the old scene cache lived
    cfg = tmp_path / "p.toml"
    cfg.write_text('seed = 3\nframes_per_map = 1\nwidth = 32\nheight = 18\nspp = 1\n'
                   '[[maps]]\nname = "hw"\nsplit = "val"\nmap = "highway"\n')
    config = load_config(cfg)
    w = FrameWorker(config, tmp_path / "ds", overlap_io=False)
    try:
        record = w.run(plan(config)[0])
    finally:
        w.close()
    assert record["scene"] == "map:highway#0" and len(record["files"]) > 10
    scene_files = [p for p in tmp_path.rglob("*") if p.suffix in (".xml", ".ply") or p.name.endswith(".labels.json")]
    assert scene_files == []


@pytest.mark.slow
def test_worker_recycling_keeps_bytes(reference, workdir, monkeypatch):
    """Workers replaced every 2 frames (bounded memory) make the same dataset."""
    from ledsim.dataset import generate, load_config

    monkeypatch.setattr(sys.modules["ledsim.dataset.generate"], "RECYCLE_FRAMES", 2)
    root = workdir / "recycled"
    s = generate(load_config(workdir / "cfg.toml"), root, workers=2, progress=False, log=lambda m: None)
    assert s.complete
    pids = {json.loads(x)["stats"]["pid"] for x in (root / "manifest.jsonl").read_text().splitlines()}
    assert len(pids) >= 3
    assert_same_dataset(reference, root)

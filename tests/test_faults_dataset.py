"""ledsim dataset / render under hostile conditions: two generators on one new ROOT, a full disk
(OpenEXR included), a changed variant, ROOT a file or read-only, reserved folder names, huge sizes,
SIGTERM, render --out semantics and stale staging folders.

Tiny frames (48x27, 1-2 spp) of the fixed wall scene; every case checks one line, the exit code,
and that nothing half-made is left (``verify`` passes after the run is finished).
"""
from __future__ import annotations

import fcntl
import hashlib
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

REPO = Path(__file__).resolve().parents[1]
SCENES = REPO / "scenes"
ENV = {**os.environ, "PYTHONPATH": str(REPO)}

CONFIG = """
name = "faults"
seed = 3
frames_per_map = {frames}
width = {width}
height = {height}
spp = 1
[illuminations]
HB = "hb"
Pattern = "checker0.5"
[[maps]]
name = "wall"
split = "train"
scene = "{scene}"
[maps.vary]
distance = [5.0, 30.0]
"""


def write_config(path: Path, frames=3, width=48, height=27, illuminations=None) -> Path:
    text = CONFIG.format(frames=frames, width=width, height=height, scene=SCENES / "wall.xml")
    if illuminations:
        text = text.replace('HB = "hb"\nPattern = "checker0.5"', illuminations)
    path.write_text(text)
    return path


def ledsim(*args, env=None, **kw) -> subprocess.Popen:
    return subprocess.Popen([sys.executable, "-m", "ledsim", *map(str, args)], cwd=REPO, env={**ENV, **(env or {})},
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, **kw)


def finish(proc, timeout=300):
    out, err = proc.communicate(timeout=timeout)
    return proc.returncode, out, err


def main_(argv, capsys):
    from ledsim.cli import main

    code = main([str(a) for a in argv])
    cap = capsys.readouterr()
    return code, cap.err.strip().splitlines()


def assert_one_line(code, err_lines, *needles, exit_code=2):
    text = "\n".join(err_lines)
    assert code == exit_code, text
    assert 1 <= len(err_lines) <= 3 and "Traceback" not in text, text
    for n in needles:
        assert n in text, (n, text)


def verified(root) -> int:
    from ledsim.dataset import verify

    problems, n = verify(root)
    assert problems == [], problems
    return n


@pytest.fixture(scope="module")
def cfg_path(tmp_path_factory):
    return write_config(tmp_path_factory.mktemp("faults_cfg") / "cfg.toml")


@pytest.fixture(scope="module")
def made(tmp_path_factory, cfg_path):
    """A finished 3-frame dataset (in this process)."""
    from ledsim.dataset import generate, load_config

    root = tmp_path_factory.mktemp("faults_made") / "ds"
    s = generate(load_config(cfg_path), root, workers=1, progress=False, log=lambda m: None)
    assert s.complete
    return root


# -- the lock ----------------------------------------------------------------------------------
def test_lock_is_taken_before_anything_is_written(cfg_path, tmp_path, capsys):
    """Another generator holding ROOT's lock: nothing is written, its temp files survive."""
    from ledsim.dataset import layout

    root = tmp_path / "ds"
    root.mkdir()
    fd = os.open(root / layout.LOCK_FILE, os.O_RDWR | os.O_CREAT)
    fcntl.flock(fd, fcntl.LOCK_EX)
    live = root / "HB" / "train" / "wall" / "ldr_color" / ".0.abcd.tmp.png"   # being written by the other
    live.parent.mkdir(parents=True)
    live.write_bytes(b"in flight")
    try:
        code, err = main_(["dataset", "generate", cfg_path, "--out", root, "--no-progress"], capsys)
    finally:
        os.close(fd)
    assert_one_line(code, err, "another 'ledsim dataset generate' is writing")
    assert not (root / layout.DATASET_FILE).exists() and live.read_bytes() == b"in flight"


def test_losing_the_race_for_a_new_root_removes_nothing(cfg_path, tmp_path, monkeypatch, capsys):
    """Two generators both find no ROOT; the one that loses the lock must not remove the ROOT
    (it is the winner's now), although this process's mkdir ran first."""
    import importlib

    gen = importlib.import_module("ledsim.dataset.generate")   # the package exports a function of that name
    from ledsim.dataset import layout

    root = tmp_path / "new"
    real_lock, held = gen._lock, []

    def winner_locks_first(r):
        fd = os.open(r / layout.LOCK_FILE, os.O_RDWR | os.O_CREAT)
        fcntl.flock(fd, fcntl.LOCK_EX)
        held.append(fd)
        (r / layout.DATASET_FILE).write_text("the winner's")
        return real_lock(r)

    monkeypatch.setattr(gen, "_lock", winner_locks_first)
    try:
        code, err = main_(["dataset", "generate", cfg_path, "--out", root, "--no-progress"], capsys)
    finally:
        for fd in held:
            os.close(fd)
    assert_one_line(code, err, "another 'ledsim dataset generate' is writing")
    assert (root / layout.DATASET_FILE).read_text() == "the winner's"


def test_concurrent_generators_on_one_new_root(cfg_path, made, tmp_path):
    """Three generators started at once on one new ROOT, three times: one makes the frames, the
    others refuse (or, started after it, find them done); the result verifies and equals a
    single run byte for byte."""
    ref = {p.relative_to(made).as_posix(): p.read_bytes() for p in made.rglob("*")
           if p.is_file() and p.name != "manifest.jsonl"}
    for rep in range(3):
        root = tmp_path / f"ds{rep}"
        procs = [ledsim("dataset", "generate", cfg_path, "--out", root, "--workers", "1", "--no-progress")
                 for _ in range(3)]
        results = [finish(p) for p in procs]
        codes = sorted(r[0] for r in results)
        errs = "\n".join(r[2] for r in results)
        assert "Traceback" not in errs and "FileNotFoundError" not in errs, errs
        made_now = sum(int(e.split(" made now")[0].rsplit("(", 1)[-1]) for c, _, e in results
                       if c == 0 and " made now" in e)
        assert made_now == 3 and set(codes) <= {0, 2} and codes.count(0) >= 1, errs
        for c, _, e in results:
            if c == 2:
                assert e.strip().splitlines()[-1].endswith("another 'ledsim dataset generate' is writing this dataset")
        assert verified(root) == 3
        got = {p.relative_to(root).as_posix(): p.read_bytes() for p in root.rglob("*")
               if p.is_file() and p.name != "manifest.jsonl"}
        assert got == ref


def test_link_or_copy_onto_an_existing_link_leaves_no_temp(tmp_path):
    from ledsim.dataset.nsdd_frame import link_or_copy

    src = tmp_path / "a" / "0.exr"
    src.parent.mkdir()
    src.write_bytes(b"depth")
    dst = tmp_path / "b" / "0.exr"
    assert link_or_copy(src, dst) is True
    assert link_or_copy(src, dst) is True          # a redone frame: dst already is src
    assert sorted(p.name for p in dst.parent.iterdir()) == ["0.exr"]
    assert os.path.samefile(src, dst)


# -- variant, ROOT, names, sizes ----------------------------------------------------------------
def test_unknown_variant_is_one_line_before_anything(cfg_path, tmp_path, capsys):
    root = tmp_path / "ds"
    code, err = main_(["dataset", "generate", cfg_path, "--out", root, "--variant", "nope_rgb", "--workers", "2",
                       "--no-progress"], capsys)
    assert_one_line(code, err, "unknown Mitsuba variant 'nope_rgb'")
    assert not root.exists()


def test_resume_with_another_variant_is_refused(cfg_path, tmp_path, capsys):
    from ledsim.render.variant import choose_variant

    auto = choose_variant(None)[0]
    other = "scalar_rgb" if auto != "scalar_rgb" else None
    if other is None:
        pytest.skip("only scalar_rgb runs here")
    root = tmp_path / "ds"
    cfg0 = write_config(tmp_path / "c0.toml", frames=0)
    assert main_(["dataset", "generate", cfg0, "--out", root, "--no-progress"], capsys)[0] == 0
    header = json.loads((root / "dataset.json").read_text())
    assert header["config"]["variant"] == auto        # "automatic" is recorded as what ran
    code, err = main_(["dataset", "generate", cfg0, "--out", root, "--variant", other, "--no-progress"], capsys)
    assert_one_line(code, err, f"variant ('{auto}' -> '{other}')")
    # that check set mitsuba to the other variant; asking again for "automatic" must set it back
    # (a cached answer once skipped mi.set_variant, and later renders here ran in the wrong one)
    import mitsuba as mi

    assert mi.variant() == other
    assert choose_variant(None)[0] == auto and mi.variant() == auto


def _rig_chain_dataset(tmp_path, capsys):
    """A dataset of 2 frames whose rig has base = "mid.toml", which names a photometry file; frame 1
    unfinished (its manifest line dropped, as a SIGTERM after frame 0 leaves it)."""
    from ledsim.photometry import write_ies

    h, v = np.arange(-80, 80.1, 4.0), np.arange(-40, 40.1, 4.0)
    write_ies(tmp_path / "hb.ies", h, v, np.full((len(h), len(v)), 1000.0))
    (tmp_path / "mid.toml").write_text('base = "nsdd"\n[camera]\nfov_h_deg = 100\n'
                                       '[lamps.high_beam_left]\nphotometry = "hb.ies"\n')
    (tmp_path / "rig.toml").write_text('base = "mid.toml"\nname = "chain"\n')
    cfg = write_config(tmp_path / "c.toml", frames=2, illuminations='HB = "hb"')
    cfg.write_text('rig = "rig.toml"\n' + cfg.read_text())
    root = tmp_path / "ds"
    assert main_(["dataset", "generate", cfg, "--out", root, "--workers", "1", "--no-progress"], capsys)[0] == 0
    manifest = root / "manifest.jsonl"
    manifest.write_text(manifest.read_text().splitlines(keepends=True)[0])
    return cfg, root, h, v


def test_resume_refuses_a_changed_rig_base_or_photometry_file(tmp_path, capsys):
    """The issue's cases: only the top rig file was fingerprinted, so a resume mixed frames of two
    rigs (fx of frame 0 != fx of frame 1) and 'verify' said OK."""
    from ledsim.photometry import write_ies

    cfg, root, h, v = _rig_chain_dataset(tmp_path, capsys)
    before = (root / "manifest.jsonl").read_text()
    mid, ies = tmp_path / "mid.toml", tmp_path / "hb.ies"
    mid_text, ies_bytes = mid.read_text(), ies.read_bytes()
    for changed, change in ((mid, lambda: mid.write_text(mid_text.replace("fov_h_deg = 100", "fov_h_deg = 60"))),
                            (ies, lambda: write_ies(ies, h, v, np.full((len(h), len(v)), 10000.0)))):   # x10
        change()
        code, err = main_(["dataset", "generate", cfg, "--out", root, "--workers", "1", "--no-progress"], capsys)
        assert_one_line(code, err, "made from other inputs", f"{changed} changed since")
        assert (root / "manifest.jsonl").read_text() == before   # no frame of the other rig added
        mid.write_text(mid_text)
        ies.write_bytes(ies_bytes)


def test_resume_with_unchanged_inputs_goes_on_also_for_older_datasets(tmp_path, capsys):
    cfg, root, _, _ = _rig_chain_dataset(tmp_path, capsys)
    header = json.loads((root / "dataset.json").read_text())
    labels = sorted(header["inputs"])
    assert "rig base 1: mid.toml" in labels and "rig base 2: rig_nsdd.toml" in labels
    assert "photometry high_beam_left: hb.ies" in labels and "scene wall: wall.xml" in labels
    del header["inputs"]   # a dataset made before inputs were recorded
    (root / "dataset.json").write_text(json.dumps(header))
    assert main_(["dataset", "generate", cfg, "--out", root, "--workers", "1", "--no-progress"], capsys)[0] == 0
    assert sorted(json.loads((root / "dataset.json").read_text())["inputs"]) == labels   # recorded from now on
    assert verified(root) == 2


def test_scene_inputs_are_the_xml_and_every_file_it_names(tmp_path):
    from ledsim.dataset.inputs import scene_files

    (tmp_path / "meshes").mkdir()
    for name in ("meshes/car.ply", "meshes/d20.ply", "sky.exr"):
        (tmp_path / name).write_bytes(b"x")
    (tmp_path / "part.xml").write_text('<scene version="3.0.0"><shape type="ply">'
                                       '<string name="filename" value="meshes/car.ply"/></shape></scene>')
    (tmp_path / "s.xml").write_text(
        '<scene version="3.0.0"><default name="d" value="20"/><include filename="part.xml"/>'
        '<emitter type="envmap"><string name="filename" value="sky.exr"/></emitter>'
        '<shape type="ply"><string name="filename" value="meshes/d$d.ply"/></shape>'
        '<shape type="ply"><string name="filename" value="meshes/car.ply"/></shape></scene>')
    assert [p.relative_to(tmp_path).as_posix() for p in scene_files(tmp_path / "s.xml")] == \
        ["s.xml", "part.xml", "meshes/car.ply", "sky.exr"]


def test_root_that_is_a_file(cfg_path, tmp_path, capsys):
    f = tmp_path / "file"
    f.write_text("mine")
    code, err = main_(["dataset", "generate", cfg_path, "--out", f, "--no-progress"], capsys)
    assert_one_line(code, err, "is a file")
    assert f.read_text() == "mine"


@pytest.mark.parametrize("name", ["dataset.json", "manifest.jsonl", "Dataset.JSON"])
def test_illumination_folder_named_like_a_root_file(tmp_path, capsys, name):
    cfg = write_config(tmp_path / "c.toml", illuminations=f'"{name}" = "hb"')
    code, err = main_(["dataset", "generate", cfg, "--out", tmp_path / "ds", "--no-progress"], capsys)
    assert_one_line(code, err, name, "taken by the dataset's own")
    assert not (tmp_path / "ds").exists()


def test_huge_sizes_refused_before_allocation(cfg_path, tmp_path, capsys):
    t0 = time.perf_counter()
    code, err = main_(["dataset", "generate", cfg_path, "--out", tmp_path / "ds", "--width", "40000",
                       "--height", "30000", "--no-progress"], capsys)
    assert_one_line(code, err, "40000x30000", "GB of memory")
    code, err = main_(["render", SCENES / "wall.xml", "--out", tmp_path / "r", "--width", "4000", "--height", "4000",
                       "--spp", "1000"], capsys)
    assert_one_line(code, err, "2^32")
    assert time.perf_counter() - t0 < 30 and not (tmp_path / "ds").exists() and not (tmp_path / "r").exists()


def test_check_frame_size_arithmetic(monkeypatch):
    from ledsim.errors import LedsimError
    from ledsim.render import limits

    monkeypatch.setattr(limits, "available_memory", lambda: 2e9)
    limits.check_frame_size(1920, 1080, 32)                      # 0.6 GB + 256 B x 2.07 Mpx = 1.13 GB
    with pytest.raises(LedsimError, match="2 workers"):
        limits.check_frame_size(1920, 1080, 32, processes=2)     # 2.26 GB > 2 GB
    with pytest.raises(LedsimError, match="2\\^32"):
        limits.check_samples(65536, 65536, 1, "spp")             # 2^32 samples
    limits.check_samples(1920, 1080, 2048, "spp")                # 4.25e9 < 2^32 - 1 = 4.29e9
    with pytest.raises(LedsimError, match="at most 2071 spp"):
        limits.check_samples(1920, 1080, 4096, "spp")            # floor((2^32 - 1) / 2073600) = 2071


# -- NaN / negative depth --------------------------------------------------------------------
def test_verify_names_nan_and_negative_depth(made, tmp_path, capsys):
    from ledsim.io.files import file_digest
    from ledsim.io import read_exr, write_exr

    root = tmp_path / "ds"
    shutil.copytree(made, root)
    rel = "HB/train/wall/distance_to_image_plane/1.exr"
    d = read_exr(root / rel)["Y"]
    d[0, :4] = np.nan
    d[2, :3] = -1.5
    write_exr(root / rel, d)
    # as if the renderer had written it: the manifest agrees with the file
    lines = (root / "manifest.jsonl").read_text().splitlines()
    recs = [json.loads(x) for x in lines]
    for r in recs:
        if rel in r["files"]:
            digest, size = file_digest(root / rel)
            r["files"][rel] = {"sha256": digest, "bytes": size}
    (root / "manifest.jsonl").write_text("".join(json.dumps(r) + "\n" for r in recs))
    (root / "Pattern/train/wall/distance_to_image_plane/1.exr").unlink()
    shutil.copyfile(root / rel, root / "Pattern/train/wall/distance_to_image_plane/1.exr")
    for r in recs:
        p = "Pattern/train/wall/distance_to_image_plane/1.exr"
        if p in r["files"]:
            r["files"][p] = r["files"][rel]
    (root / "manifest.jsonl").write_text("".join(json.dumps(r) + "\n" for r in recs))
    code = __import__("ledsim.cli", fromlist=["main"]).main(["dataset", "verify", str(root)])
    out = capsys.readouterr().out.strip().splitlines()
    assert code == 1
    assert out == [f"frame train/wall/1: {rel} has 4 NaN and 3 negative depth pixel(s)"], out


# -- SIGTERM ---------------------------------------------------------------------------------
def _wait_for(pred, proc, timeout=120):
    t0 = time.time()
    while not pred():
        assert proc.poll() is None, proc.communicate()
        assert time.time() - t0 < timeout
        time.sleep(0.05)


def test_sigterm_stops_generate_like_ctrl_c(tmp_path):
    cfg = write_config(tmp_path / "c.toml", frames=6)
    root = tmp_path / "ds"
    proc = ledsim("dataset", "generate", cfg, "--out", root, "--workers", "2", "--no-progress")
    manifest = root / "manifest.jsonl"
    _wait_for(lambda: manifest.exists() and manifest.read_text().count("\n") >= 1, proc)
    proc.send_signal(signal.SIGTERM)
    code, _, err = finish(proc)
    assert code == 130 and "Traceback" not in err, err
    assert "interrupted: rerun the same command to finish" in err
    code, _, err = finish(ledsim("dataset", "generate", cfg, "--out", root, "--no-progress"))
    assert code == 0, err
    assert verified(root) == 6


def _no_temp_files(root):
    from ledsim.dataset import layout

    return [p for p in Path(root).rglob("*") if layout.is_temp(p.name)] == []


def test_sigterm_during_a_render_stops_generate_workers_1(tmp_path):
    """One worker in the driver's process: the signal lands in the frame's render (drjit kernels)."""
    cfg = write_config(tmp_path / "c.toml", frames=4, width=160, height=90)
    root = tmp_path / "ds"
    proc = ledsim("dataset", "generate", cfg, "--out", root, "--workers", "1", "--no-progress")
    manifest = root / "manifest.jsonl"
    _wait_for(lambda: manifest.exists() and manifest.read_text().count("\n") >= 1, proc)
    proc.send_signal(signal.SIGTERM)   # the next frame is loading or rendering now
    code, _, err = finish(proc)
    assert code == 130 and "Traceback" not in err and "FAILED" not in err, err
    assert "interrupted: rerun the same command to finish" in err
    assert _no_temp_files(root)
    code, _, err = finish(ledsim("dataset", "generate", cfg, "--out", root, "--no-progress", "--workers", "1"))
    assert code == 0, err
    assert verified(root) == 4


def test_interrupt_wrapped_by_drjit_is_not_a_failed_frame(tmp_path, capsys, monkeypatch):
    """drjit re-raises a KeyboardInterrupt from inside a kernel as RuntimeError('drjit.custom(): ...'):
    the pending signal, not the message, decides that the run stops (exit 130) and nothing failed."""
    from ledsim.dataset.frame import FrameWorker

    cfg = write_config(tmp_path / "c.toml", frames=2)
    root = tmp_path / "ds"
    load = FrameWorker._load
    calls = []

    def load_then_sigterm(self, job):
        loaded = load(self, job)
        calls.append(job.id)
        if len(calls) == 2:   # the second frame: the first one is finished
            try:
                os.kill(os.getpid(), signal.SIGTERM)
                time.sleep(5)   # the handler raises here
            except KeyboardInterrupt as exc:
                raise RuntimeError("drjit.custom(): error while evaluating the custom operation") from exc
        return loaded

    monkeypatch.setattr(FrameWorker, "_load", load_then_sigterm)
    before = signal.getsignal(signal.SIGTERM)   # not always SIG_DFL: an earlier test's ray.init sets one
    code, err = main_(["dataset", "generate", cfg, "--out", root, "--workers", "1", "--no-progress"], capsys)
    assert code == 130 and not any("FAILED" in line for line in err), err
    assert "  interrupted: rerun the same command to finish" in err
    assert signal.getsignal(signal.SIGTERM) is before   # handlers put back
    monkeypatch.setattr(FrameWorker, "_load", load)
    code, err = main_(["dataset", "generate", cfg, "--out", root, "--workers", "1", "--no-progress"], capsys)
    assert code == 0, err
    assert verified(root) == 2


def test_a_failure_without_a_signal_still_fails_the_frame(tmp_path, capsys, monkeypatch):
    from ledsim.dataset.frame import FrameWorker

    def broken(self, job):
        raise RuntimeError("drjit.custom(): a real error")

    monkeypatch.setattr(FrameWorker, "_load", broken)
    cfg = write_config(tmp_path / "c.toml", frames=1)
    code, err = main_(["dataset", "generate", cfg, "--out", tmp_path / "ds", "--workers", "1", "--no-progress"],
                      capsys)
    assert code == 1 and any("FAILED" in line and "a real error" in line for line in err), err


# -- render --out ----------------------------------------------------------------------------
RTINY = ["--width", "32", "--height", "18", "--spp", "1", "-q", "-p", "hb"]


def digest(folder):
    return {p.relative_to(folder).as_posix(): hashlib.sha256(p.read_bytes()).hexdigest()
            for p in sorted(folder.rglob("*")) if p.is_file()}


def test_render_out_semantics(tmp_path, capsys):
    out = tmp_path / "out"
    assert main_(["render", SCENES / "wall.xml", "--out", out, *RTINY], capsys)[0] == 0
    first = digest(out)
    (out / "checker0.5").mkdir()
    (out / "checker0.5" / "hdr_color.exr").write_bytes(b"stale, not in camera_params")
    # a non-empty --out without --overwrite: refused, untouched
    code, err = main_(["render", SCENES / "wall.xml", "--out", out, *RTINY, "--seed", "1"], capsys)
    assert_one_line(code, err, "not empty", "--overwrite")
    assert (out / "checker0.5" / "hdr_color.exr").exists()
    # --overwrite replaces the folder whole: the stale illumination is gone
    assert main_(["render", SCENES / "wall.xml", "--out", out, *RTINY, "--overwrite"], capsys)[0] == 0
    assert digest(out) == first
    assert [p.name for p in tmp_path.iterdir()] == ["out"]        # no staging / old folder left
    # an empty folder is fine; a file is refused
    empty = tmp_path / "empty"
    empty.mkdir()
    assert main_(["render", SCENES / "wall.xml", "--out", empty, *RTINY], capsys)[0] == 0
    assert digest(empty) == first
    f = tmp_path / "f"
    f.write_text("x")
    code, err = main_(["render", SCENES / "wall.xml", "--out", f, *RTINY, "--overwrite"], capsys)
    assert_one_line(code, err, "is a file")


def _hidden(folder):
    return sorted(p.name for p in Path(folder).rglob(".*"))


def test_overwrite_replaces_only_an_earlier_render(tmp_path, capsys, monkeypatch):
    """The issue's case: `cd proj && ledsim render wall.xml --out . --overwrite` deleted the scene."""
    proj = tmp_path / "proj"
    proj.mkdir()
    shutil.copy(SCENES / "wall.xml", proj / "wall.xml")
    (proj / "notes.txt").write_text("mine")
    mine = digest(proj)
    monkeypatch.chdir(proj)
    for out, needle in ((".", "current folder"), (proj, "current folder"), (tmp_path, "current folder")):
        code, err = main_(["render", "wall.xml", "--out", out, *RTINY, "--overwrite"], capsys)
        assert_one_line(code, err, needle)
    monkeypatch.chdir(tmp_path / "..")
    for out in (proj, tmp_path):   # the scene's folder and its parent, from elsewhere
        code, err = main_(["render", proj / "wall.xml", "--out", out, *RTINY, "--overwrite"], capsys)
        assert_one_line(code, err, "not an earlier ledsim render", "no readable camera_params.json")
    assert digest(proj) == mine and _hidden(tmp_path) == []
    render = tmp_path / "render"
    assert main_(["render", SCENES / "wall.xml", "--out", render, *RTINY], capsys)[0] == 0
    (render / "hb" / "mine.exr").write_bytes(b"a user's file in a render")
    code, err = main_(["render", SCENES / "wall.xml", "--out", render, *RTINY, "--overwrite"], capsys)
    assert_one_line(code, err, "not an earlier ledsim render", "hb/mine.exr, which a render does not write")
    (render / "hb" / "mine.exr").unlink()
    params = json.loads((render / "camera_params.json").read_text())
    (render / "camera_params.json").write_text(json.dumps({**params, "versions": {}}))
    code, err = main_(["render", SCENES / "wall.xml", "--out", render, *RTINY, "--overwrite"], capsys)
    assert_one_line(code, err, "not one ledsim wrote")


def test_overwrite_through_a_symlink_replaces_the_render_behind_it(tmp_path, capsys):
    real, link = tmp_path / "run1", tmp_path / "latest"
    assert main_(["render", SCENES / "wall.xml", "--out", real, *RTINY], capsys)[0] == 0
    link.symlink_to(real.name)
    assert main_(["render", SCENES / "wall.xml", "--out", link, *RTINY, "--seed", "7", "--overwrite"], capsys)[0] == 0
    assert link.is_symlink() and link.resolve() == real.resolve()
    assert json.loads((real / "camera_params.json").read_text())["seed"] == 7
    assert sorted(p.name for p in tmp_path.iterdir()) == ["latest", "run1"]   # no .latest/.run1.partial-*


@pytest.mark.skipif(os.geteuid() == 0, reason="root writes into read-only folders: run as a user to test this")
def test_overwrite_refuses_a_read_only_render(tmp_path, capsys):
    out = tmp_path / "rof"
    assert main_(["render", SCENES / "wall.xml", "--out", out, *RTINY], capsys)[0] == 0
    before = digest(out)
    for folder in (out / "hb", out):
        folder.chmod(0o555)
    try:
        code, err = main_(["render", SCENES / "wall.xml", "--out", out, *RTINY, "--overwrite"], capsys)
        assert_one_line(code, err, "is read-only")
        assert digest(out) == before and sorted(p.name for p in tmp_path.iterdir()) == ["rof"]
    finally:
        for folder in (out, out / "hb"):
            folder.chmod(0o755)


def test_render_removes_stale_staging_of_dead_renders_only(tmp_path, capsys):
    dead = subprocess.Popen(["true"])
    dead.wait()
    stale = tmp_path / f".out.partial-{dead.pid}-abc"
    stale_old = tmp_path / f".out.old-{dead.pid}-def"
    live = tmp_path / f".out.partial-{os.getpid()}-ghi"
    other = tmp_path / f".other.partial-{dead.pid}-x"
    for d in (stale, stale_old, live, other):
        d.mkdir()
        (d / "x.exr").write_bytes(b"x")
    assert main_(["render", SCENES / "wall.xml", "--out", tmp_path / "out", *RTINY], capsys)[0] == 0
    assert not stale.exists() and not stale_old.exists()
    assert live.exists() and other.exists()


def test_sigterm_render_leaves_nothing(tmp_path):
    out = tmp_path / "out"
    proc = ledsim("render", SCENES / "demo_street.xml", "--out", out, "--width", "320", "--height", "180",
                  "--spp", "256", "-p", "hb", "-p", "checker0.5")
    seen = []
    while not (seen and seen[-1].startswith("ledsim: ") and " spp" in seen[-1] and ", variant " in seen[-1]):
        seen.append(proc.stderr.readline())   # (library warnings may come first)
        assert seen[-1], seen                 # the log line: the scene is loaded, rendering starts
    proc.send_signal(signal.SIGTERM)
    code, _, err = finish(proc)
    assert code == 130 and err.strip().splitlines()[-1] == "ledsim: interrupted", err
    assert list(tmp_path.iterdir()) == []


# -- a full disk (a private tmpfs) -------------------------------------------------------------
def _can_mount_tmpfs() -> bool:
    if not shutil.which("unshare"):
        return False
    r = subprocess.run(["unshare", "-rm", "sh", "-c", "mount -t tmpfs -o size=64k tmpfs /mnt"],
                       capture_output=True, timeout=30)
    return r.returncode == 0


DISK_SCRIPT = r"""
set -u
M="$1"; CFG="$2"; PY="$3"
mount -t tmpfs -o size=2m tmpfs "$M" || exit 99
# 1. full at the start: one line, nothing made
dd if=/dev/zero of="$M/filler" bs=4k 2>/dev/null
"$PY" -m ledsim dataset generate "$CFG" --out "$M/ds" --no-progress --workers 1 > "$M/../o1" 2> "$M/../e1"; echo "rc1=$?"
ls -A "$M"
rm "$M/filler"
# 2. 24 KiB left after dataset.json: the first EXR of the first frame hits it; the run stops there
free=$(df -k --output=avail "$M" | tail -1)
dd if=/dev/zero of="$M/filler" bs=1k count=$((free - 24)) 2>/dev/null
"$PY" -m ledsim dataset generate "$CFG" --out "$M/ds" --no-progress --workers 2 > "$M/../o2" 2> "$M/../e2"; echo "rc2=$?"
# 3. space again: the same command finishes, and the dataset verifies
rm "$M/filler"
mount -o remount,size=64m "$M"
"$PY" -m ledsim dataset generate "$CFG" --out "$M/ds" --no-progress --workers 1 > "$M/../o3" 2> "$M/../e3"; echo "rc3=$?"
"$PY" -m ledsim dataset verify "$M/ds" > "$M/../o4" 2>&1; echo "rc4=$?"
# 4. the finished dataset on a read-only file system: one line
mount -o remount,ro "$M"
"$PY" -m ledsim dataset generate "$CFG" --out "$M/ds" --no-progress > "$M/../o5" 2> "$M/../e5"; echo "rc5=$?"
"""


@pytest.mark.skipif(not _can_mount_tmpfs(), reason="no private mount namespace (unshare -rm) here")
def test_full_disk_and_read_only_in_a_private_tmpfs(tmp_path):
    cfg = write_config(tmp_path / "c.toml", frames=3, width=160, height=90)
    work = tmp_path / "w"
    mnt = work / "mnt"
    mnt.mkdir(parents=True)
    script = tmp_path / "disk.sh"
    script.write_text(DISK_SCRIPT)
    r = subprocess.run(["unshare", "-rm", "sh", str(script), str(mnt), str(cfg), sys.executable],
                       capture_output=True, text=True, timeout=500, cwd=REPO, env=ENV)
    res = dict(line.split("=", 1) for line in r.stdout.splitlines() if line.startswith("rc"))
    listing = [x for x in r.stdout.splitlines() if not x.startswith("rc")]
    err = {k: (work / f"e{k}").read_text() if (work / f"e{k}").exists() else "" for k in "1235"}
    # 1. full at the start
    assert res["rc1"] == "2", err["1"]
    assert err["1"].count("\n") == 1 and "the disk is full" in err["1"] and "Traceback" not in err["1"], err["1"]
    assert listing == ["filler"], listing                  # no empty ROOT left
    # 2. full in the middle, at an OpenEXR write: one FAILED line, stopped
    assert res["rc2"] == "1", err["2"]
    failed = [x for x in err["2"].splitlines() if x.startswith("ledsim dataset: FAILED")]
    assert len(failed) == 1 and "No space left on device" in failed[0] and "OpenEXR" in failed[0], err["2"]
    assert "stopped: the disk is full" in err["2"] and "Traceback" not in err["2"]
    # 3. resumed with space: complete and verified
    assert res["rc3"] == "0", err["3"]
    assert res["rc4"] == "0", (work / "o4").read_text()
    assert "OK, 3 frames" in (work / "o4").read_text()
    # 4. read-only
    assert res["rc5"] == "2", err["5"]
    assert err["5"].count("\n") == 1 and "not writable" in err["5"] and "Read-only" in err["5"], err["5"]

"""`ledsim render` end to end: outputs, determinism, shared ground truth, and every bad input."""
import hashlib
import json
import os
import subprocess
import sys

import numpy as np
import pytest

from ledsim_testing import REPO, SCENES, write_rig
from ledsim.cli import main
from ledsim.errors import LedsimError
from ledsim.io import read_exr, read_png

TINY = ["--width", "48", "--height", "27", "--spp", "2"]


def digest(folder):
    return {p.relative_to(folder).as_posix(): hashlib.sha256(p.read_bytes()).hexdigest()
            for p in sorted(folder.rglob("*")) if p.is_file()}


@pytest.fixture(scope="module")
def demo_render(tmp_path_factory):
    out = tmp_path_factory.mktemp("render") / "demo"
    assert main(["render", str(SCENES / "demo_street.xml"), "-p", "checker0.5", "-p", "hb", "--out", str(out),
                 "-q", *TINY]) == 0
    return out


def test_outputs_and_formats(demo_render):
    names = set(digest(demo_render))
    for f in ["distance_to_image_plane.exr", "distance_to_camera.exr", "normals.exr", "instance_segmentation.png",
              "semantic_segmentation.png", "headlight_uv.exr", "camera_params.json", "preview.png",
              "checker0.5/hdr_color.exr", "checker0.5/ldr_color.png", "hb/hdr_color.exr", "hb/ldr_color.png"]:
        assert f in names
    depth = read_exr(demo_render / "distance_to_image_plane.exr")
    assert list(depth) == ["Y"] and depth["Y"].dtype == np.float32 and depth["Y"].shape == (27, 48)
    assert np.isinf(depth["Y"][0]).any() and np.isfinite(depth["Y"][-1]).all()  # sky at the top, road below
    inst = read_png(demo_render / "instance_segmentation.png")
    assert inst.dtype == np.uint16
    uv = read_exr(demo_render / "headlight_uv.exr")
    assert set(uv) == {"U", "V", "visible"}
    params = json.loads((demo_render / "camera_params.json").read_text())
    # --spp 2: the default ldsampler takes powers of four (sampling.py), so 4 are rendered
    assert params["width"] == 48 and params["spp"] == 4 and params["sampler"] == "ldsampler" and params["variant"]
    assert set(params["lamps"]) >= {"hd_module", "high_beam_left", "low_beam_right"}
    assert all(len(l["sha256"]) == 64 for l in params["lamps"].values())
    assert not any(p.name.startswith(".") for p in demo_render.parent.iterdir())  # no staging left


def test_same_seed_same_bytes(demo_render, tmp_path):
    again = tmp_path / "again"
    assert main(["render", str(SCENES / "demo_street.xml"), "-p", "checker0.5", "-p", "hb", "--out", str(again),
                 "-q", *TINY]) == 0
    a, b = digest(demo_render), digest(again)
    assert a == b  # every file, camera_params.json included
    other = tmp_path / "seed1"
    assert main(["render", str(SCENES / "demo_street.xml"), "-p", "hb", "--out", str(other), "-q", "--seed", "1",
                 *TINY]) == 0
    assert digest(other)["hb/hdr_color.exr"] != a["hb/hdr_color.exr"]


def test_pattern_and_high_beam_share_ground_truth(tmp_path):
    from ledsim.headlight import parse_illumination
    from ledsim.render import RenderSettings, SceneRenderer
    from ledsim.rig import Rig

    r = SceneRenderer(SCENES / "demo_street.xml", Rig.load(None).with_camera(width=48, height=27), RenderSettings(spp=1))
    gt0 = r.ground_truth()
    pattern = r.render(parse_illumination("checker0.5"))
    gt1 = r.ground_truth()
    hb = r.render(parse_illumination("hb"))
    gt2 = r.ground_truth()
    for field in ("depth_z", "normals", "instance", "semantic", "headlight_u", "headlight_visible"):
        a, b, c = getattr(gt0, field), getattr(gt1, field), getattr(gt2, field)
        assert np.array_equal(a, b, equal_nan=True) and np.array_equal(b, c, equal_nan=True)
    assert not np.array_equal(pattern, hb)


def test_demo_labels(demo_render):
    sem = read_png(demo_render / "semantic_segmentation.png")
    from ledsim.semantics import CLASS_IDS

    present = set(np.unique(sem))
    assert {CLASS_IDS["road"], CLASS_IDS["sky"], CLASS_IDS["building"]} <= present


def run_cli(*args, cwd=None):
    return subprocess.run([sys.executable, "-m", "ledsim", *args], capture_output=True, text=True, cwd=cwd,
                          env={**os.environ, "PYTHONPATH": str(REPO)})


def assert_one_line_error(proc, *needles):
    assert proc.returncode == 2, proc.stderr
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and "Traceback" not in proc.stderr, proc.stderr
    for n in needles:
        assert n in lines[0], lines[0]


@pytest.mark.parametrize("case", ["missing", "malformed", "not_a_scene", "mitsuba_error"])
def test_bad_scene_files(tmp_path, case):
    scene = tmp_path / f"{case}.xml"
    if case == "malformed":
        scene.write_text("<scene version='3.0.0'><shape type='sphere'></scene>")
    elif case == "not_a_scene":
        scene.write_text("<html></html>")
    elif case == "mitsuba_error":
        scene.write_text("<scene version='3.0.0'><shape type='no_such_plugin'/></scene>")
    out = tmp_path / "out"
    proc = run_cli("render", str(scene), "--out", str(out), *TINY)
    assert_one_line_error(proc, str(scene))
    assert not out.exists()


@pytest.mark.parametrize("spec,needle", [("checkers0.5", "unknown pattern"), ("checker0.25", "dmd"),
                                         ("checker0.5+full", "two HD-module patterns")])
def test_bad_patterns(tmp_path, spec, needle):
    out = tmp_path / "out"
    proc = run_cli("render", str(SCENES / "wall.xml"), "-p", spec, "--out", str(out), *TINY)
    assert_one_line_error(proc, needle)
    assert not out.exists()


def test_unknown_lamp_and_bad_photometry(tmp_path):
    out = tmp_path / "out"
    assert_one_line_error(run_cli("render", str(SCENES / "wall.xml"), "--photometry", "fog_lamp=x.ies",
                                  "--out", str(out), *TINY), "unknown lamp 'fog_lamp'")
    bad = tmp_path / "bad.ies"
    bad.write_text("IES:LM-63-2019\nTILT=NONE\n1 -1 1 3 2 3 2 0 0 0\n1 1 0\n0 5 10\n0 10\n1 2\n")
    assert_one_line_error(run_cli("render", str(SCENES / "wall.xml"), "--photometry", f"low_beam_left={bad}",
                                  "--out", str(out), *TINY), str(bad))
    assert not out.exists()


@pytest.mark.parametrize("content,needle", [("[camera\nwidth = 3", "malformed TOML"),
                                            ("[camera]\nwidth = -5\n", "width"),
                                            ("[camera]\nzoom = 2\n", "unknown key"),
                                            ("[lamps.x]\noffset = [1, 2]\nphotometry = 'high_beam_r112.ies'\n", "offset"),
                                            ("[lamps.x]\nphotometry = 'nope.ies'\n", "nope.ies")])
def test_malformed_rig_files(tmp_path, content, needle):
    rig = tmp_path / "rig.toml"
    rig.write_text(content)
    out = tmp_path / "out"
    assert_one_line_error(run_cli("render", str(SCENES / "wall.xml"), "--rig", str(rig), "--out", str(out), *TINY),
                          str(rig), needle)
    assert not out.exists()


def test_unwritable_output(tmp_path):
    blocker = tmp_path / "file"
    blocker.write_text("x")
    assert_one_line_error(run_cli("render", str(SCENES / "wall.xml"), "--out", str(blocker / "sub"), *TINY),
                          "not writable")
    if os.geteuid() != 0:  # root ignores permission bits
        ro = tmp_path / "ro"
        ro.mkdir()
        ro.chmod(0o500)
        assert_one_line_error(run_cli("render", str(SCENES / "wall.xml"), "--out", str(ro / "o"), *TINY), "not writable")


def test_rig_show_round_trips(tmp_path):
    proc = run_cli("rig", "show")
    assert proc.returncode == 0
    (tmp_path / "rig.toml").write_text(proc.stdout)
    import dataclasses

    from ledsim.rig import Rig

    printed = dataclasses.replace(Rig.load(tmp_path / "rig.toml"), source="")
    assert printed == dataclasses.replace(Rig.load(None), source="")


def test_rig_base_overrides_only_what_it_names(tmp_path):
    """``base = "nsdd"`` + one key: the preset with that key changed, every lamp kept; a lamp table
    merges key by key; a base file's relative photometry resolves beside the base."""
    import dataclasses

    from ledsim.rig import Rig

    nsdd = Rig.load(None)
    (tmp_path / "wide.toml").write_text('base = "nsdd"\nname = "wide"\n[camera]\nfov_h_deg = 100.0\n'
                                        '[lamps.high_beam_left]\npitch_deg = -1.0\n')
    wide = Rig.load(tmp_path / "wide.toml")
    assert wide.camera == dataclasses.replace(nsdd.camera, fov_h_deg=100.0)
    assert wide.lamps["high_beam_left"] == dataclasses.replace(nsdd.lamps["high_beam_left"], pitch_deg=-1.0)
    assert {k: v for k, v in wide.lamps.items() if k != "high_beam_left"} == \
        {k: v for k, v in nsdd.lamps.items() if k != "high_beam_left"}
    assert (wide.hd_module, wide.sky, wide.sensor, wide.glare) == (nsdd.hd_module, nsdd.sky, nsdd.sensor, nsdd.glare)
    sub = tmp_path / "sub"
    sub.mkdir()
    (sub / "mine.ies").write_bytes((REPO / "photometry" / "high_beam_r112.ies").read_bytes())
    (sub / "base.toml").write_text('[lamps.spot]\nphotometry = "mine.ies"\n')
    (tmp_path / "top.toml").write_text('base = "sub/base.toml"\n[camera]\nwidth = 64\n')
    top = Rig.load(tmp_path / "top.toml")
    assert top.lamps["spot"].photometry == str((sub / "mine.ies").resolve()) and top.camera.width == 64
    (tmp_path / "loop.toml").write_text('base = "loop.toml"\n')
    with pytest.raises(LedsimError, match="includes itself"):
        Rig.load(tmp_path / "loop.toml")


def test_scalar_fallback_gives_the_same_ground_truth(demo_render, tmp_path):
    """Without a working LLVM, scalar_rgb renders the same ground truth (slowly, pixel by pixel)."""
    out = tmp_path / "scalar"
    env = {**os.environ, "PYTHONPATH": str(REPO), "LEDSIM_VARIANT": "scalar_rgb"}
    proc = subprocess.run([sys.executable, "-m", "ledsim", "render", str(SCENES / "demo_street.xml"), "-p", "hb",
                           "--out", str(out), "-q", *TINY], capture_output=True, text=True, env=env)
    assert proc.returncode == 0, proc.stderr
    assert json.loads((out / "camera_params.json").read_text())["variant"] == "scalar_rgb"
    # scalar and LLVM variants use different ray-triangle code: rays grazing an edge may differ
    for name in ("instance_segmentation.png", "semantic_segmentation.png"):
        assert np.mean(read_png(out / name) == read_png(demo_render / name)) > 0.99
    a = read_exr(out / "distance_to_image_plane.exr")["Y"]
    b = read_exr(demo_render / "distance_to_image_plane.exr")["Y"]
    assert np.mean(np.isclose(a, b, rtol=1e-4) | (np.isinf(a) & np.isinf(b))) > 0.99
    hb_llvm = read_exr(demo_render / "hb" / "hdr_color.exr")
    hb_scalar = read_exr(out / "hb" / "hdr_color.exr")
    assert np.median(hb_scalar["G"]) == pytest.approx(np.median(hb_llvm["G"]), rel=0.2)


@pytest.mark.parametrize("name", ["demo_street.xml", "wall.xml", "flat_road.xml"])
def test_shipped_scenes_load_in_plain_mitsuba(name):
    """The scenes are plain Mitsuba 3 XML: they load and render without ledsim."""
    code = (
        "import mitsuba as mi, numpy as np, sys; mi.set_variant('scalar_rgb'); "
        "s = mi.load_file(sys.argv[1]); "
        "print(len(s.shapes()), len(s.sensors()))"
    )
    proc = subprocess.run([sys.executable, "-c", code, str(SCENES / name)], capture_output=True, text=True)
    assert proc.returncode == 0, proc.stderr
    shapes, sensors = map(int, proc.stdout.split())
    assert shapes >= 1 and sensors == (1 if name == "demo_street.xml" else 0)


def test_srgb_encoding_matches_colour_science():
    import colour

    from ledsim.render.outputs import encode_ldr, srgb_encode

    x = np.linspace(0, 1, 10001, dtype=np.float32)
    assert np.allclose(srgb_encode(x), colour.cctf_encoding(x.astype(np.float64), function="sRGB"), atol=2e-6)
    # the fixed exposure: white maps to 255, 18 % grey of white to 118 (sRGB of 0.18)
    hdr = np.array([[[5.0] * 3, [0.9] * 3, [50.0] * 3]], np.float32)  # cd/m^2
    assert encode_ldr(hdr, 5.0).tolist() == [[[255] * 3, [118] * 3, [255] * 3]]


def test_encode_ldr_is_srgb_encode_of_the_exposed_image():
    """encode_ldr's in-place steps give exactly the bytes of srgb_encode on the clipped exposure."""
    from ledsim.render.outputs import encode_ldr, srgb_encode

    hdr = np.random.default_rng(0).uniform(-1.0, 8.0, (200, 300, 3)).astype(np.float32)
    hdr[0, :4, 0] = [np.nan, np.inf, -np.inf, 0.0031308 * 5.0]   # specials and the curve's knee
    hdr[1, :256, 1] = np.arange(256, dtype=np.float32) / 255 * 5.0
    linear = np.clip(np.nan_to_num(hdr, nan=0.0, posinf=5.0) / np.float32(5.0), 0.0, 1.0)
    expected = np.round(srgb_encode(linear) * np.float32(255.0)).astype(np.uint8)
    assert np.array_equal(encode_ldr(hdr, 5.0), expected)

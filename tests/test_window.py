"""The trainer's window (render only the centre crop at the network's size) against full-frame renders.

Geometry by hand; ground truth exactly equal to the full frame's at the rays that coincide (scale 1/3:
the window pixel centre is the centre of the middle full-frame pixel of its 3x3 block); colour equal
to the box-downsampled (2x2) centre crop within Monte Carlo noise; boxes in window pixels; the
`[window]` dataset key, its fingerprint and `ledsim render --window`.
"""
from __future__ import annotations

import json

import numpy as np
import pytest

from ledsim_testing import SCENES
from ledsim.errors import LedsimError
from ledsim.render.window import Window


# -- geometry ------------------------------------------------------------------------------------
def test_paper_window_geometry():
    w = Window.make(640, 320, 1920, 1080)
    assert w.film == (960, 540) and w.crop_offset == (640, 220) and w.offset == (320, 110)
    assert w.film_dict() == {"width": 960, "height": 540, "crop_offset_x": 320, "crop_offset_y": 110,
                             "crop_width": 320, "crop_height": 320}
    from ledsim.rig import CameraConfig

    K_full = CameraConfig().intrinsics()
    K = w.intrinsics(K_full)
    f = 960 / np.tan(np.radians(60.0))            # 1920/2 / tan(120 deg / 2)
    np.testing.assert_allclose(K, [[f / 2, 0, 160], [0, f / 2, 160], [0, 0, 1]])
    # a point projects where the full frame puts it, minus the crop offset, scaled
    X = np.array([1.3, -0.4, 7.0])
    uv_full = (K_full @ X)[:2] / X[2]
    uv_win = (K @ X)[:2] / X[2]
    np.testing.assert_allclose(uv_win, (uv_full - [640, 220]) / 2)
    rec = w.camera_entry(K_full)
    assert (rec["crop"], rec["size"], rec["film"], rec["offset"]) == (640, 320, [960, 540], [320, 110])


@pytest.mark.parametrize("frame, crop", [((1920, 1080), 640), ((1921, 1081), 641), ((192, 108), 64),
                                         ((1920, 1080), 1080), ((100, 61), 20)])
def test_offsets_round_like_the_protocol_centre_crop(frame, crop):
    from led_depth.protocol import Protocol

    top, left, _, _ = Protocol(crop=crop, size=None).crop_box(frame[1], frame[0])
    assert Window.make(crop, crop, *frame).crop_offset == (left, top)   # scale 1 is always valid


def test_rectangular_window():
    w = Window.make([480, 640], [240, 320], 1920, 1080)
    assert w.film == (960, 540) and w.offset == (320, 150) and (w.width, w.height) == (320, 240)
    assert w.camera_entry(np.eye(3))["size"] == [240, 320]


@pytest.mark.parametrize("crop, size, frame, needle", [
    (640, 300, (1920, 1080), "size 288 works"),   # 15/32: film 900 x 506.25; 288/640 = 0.45: 864 x 486, offset (288, 99)
    (641, 320, (1920, 1080), "between pixels"),
    (1200, 600, (1920, 1080), "larger than the 1920x1080 frame"),
    ([480, 640], [240, 240], (1920, 1080), "scaled by one factor"),
    (0, 320, (1920, 1080), "positive whole number"),
    (640.0, 320, (1920, 1080), "positive whole number"),
])
def test_bad_windows_are_one_line_errors(crop, size, frame, needle):
    with pytest.raises(LedsimError) as e:
        Window.make(crop, size, *frame)
    assert needle in str(e.value) and "\n" not in str(e.value)


def test_suggested_size_is_valid():
    with pytest.raises(LedsimError) as e:
        Window.make(641, 320, 1920, 1080)
    size = int(str(e.value).rsplit("size ", 1)[1].split()[0])
    w = Window.make(641, size, 1920, 1080)
    assert w.film[0] == 1920 * size / 641


# -- rendering -----------------------------------------------------------------------------------
def _renderers(scene, width, height, window, spp_full, spp_window, seeds=(1,), max_depth=3):
    from ledsim.render import SceneRenderer
    from ledsim.render.renderer import RenderSettings
    from ledsim.rig import Rig

    rig = Rig.load(None).with_camera(width=width, height=height)
    full = [SceneRenderer(scene, rig, RenderSettings(spp=spp_full, seed=s, max_depth=max_depth)) for s in seeds[:1]]
    lamps = full[0].lamps
    full += [SceneRenderer(scene, rig, RenderSettings(spp=spp_full, seed=s, max_depth=max_depth), lamps=lamps)
             for s in seeds[1:]]
    win = SceneRenderer(scene, rig, RenderSettings(spp=spp_window, seed=99, max_depth=max_depth, window=window),
                        lamps=lamps)
    return full, win


@pytest.fixture(scope="module")
def thirds():
    """demo_street: 288x162 full frame and its 96 -> 32 window (scale 1/3)."""
    w = Window.make(96, 32, 288, 162)
    (full,), win = _renderers(str(SCENES / "demo_street.xml"), 288, 162, w, 1, 1)
    return w, full, win, full.record([]), win.record([])


def test_ground_truth_equals_the_coinciding_full_frame_rays(thirds):
    """At scale 1/3 window pixel (x, y) is full-frame pixels left + 3x .. left + 3x + 2: its centre is
    the centre of full-frame pixel (left + 3x + 1, top + 3y + 1), so both cast the same ray."""
    w, _, _, rf, rw = thirds
    gf, gw = rf.ground_truth, rw.ground_truth
    left, top = w.crop_offset
    pick = lambda a: a[top + 1:top + 96:3, left + 1:left + 96:3]  # noqa: E731
    assert gw.depth_z.shape == (32, 32)
    # float32 rays from two films differ in the last bits: 1e-5 of the depth, 1e-3 HD-module pixel
    for name, rtol, atol in (("depth_z", 2e-5, 0), ("depth_radial", 2e-5, 0), ("headlight_u", 0, 2e-3),
                             ("headlight_v", 0, 2e-3)):
        a, b = pick(getattr(gf, name)), getattr(gw, name)
        assert (np.isfinite(a) == np.isfinite(b)).all(), name
        ok = np.isfinite(a)
        assert ok.sum() > 300, name
        np.testing.assert_allclose(b[ok], a[ok], rtol=rtol, atol=atol, err_msg=name)
    # the rays themselves: same origin, directions equal to float32 rounding
    from ledsim.render.groundtruth import pixel_centre_rays

    def rays(r, w_, h_):
        ray = pixel_centre_rays(r.loaded.sensor, w_, h_)
        return [np.stack([np.asarray(c) for c in (v.x, v.y, v.z)], -1).reshape(h_, w_, 3) for v in (ray.o, ray.d)]

    (of, df), (ow, dw) = rays(thirds[1], 288, 162), rays(thirds[2], 32, 32)
    np.testing.assert_allclose(ow, pick(of), atol=1e-6)
    np.testing.assert_allclose(dw, pick(df), atol=2e-6)
    # discrete quantities: equal but where a ray grazes an edge and the last bit picks the face
    same_normal = np.abs(gw.normals - pick(gf.normals)).max(axis=-1) < 1e-4
    assert same_normal.mean() > 0.995, same_normal.mean()
    for name in ("semantic", "instance", "headlight_visible"):
        assert (getattr(gw, name) == pick(getattr(gf, name))).mean() > 0.995, name
    assert len(np.unique(gw.semantic)) >= 4 and gw.headlight_visible.sum() > 50   # objects and pattern in view
    # a one-pixel shift of the correspondence is detected
    shifted = gf.depth_z[top + 2:top + 97:3, left + 1:left + 96:3]
    assert not np.allclose(np.nan_to_num(shifted, posinf=0), np.nan_to_num(gw.depth_z, posinf=0), rtol=1e-3)


def test_window_K_projects_ground_truth_rays_onto_their_pixels(thirds):
    """A point on the ray through window pixel (i, j)'s centre projects with the window's K to
    (i + 0.5, j + 0.5) and with its K_opencv to (i, j)."""
    from ledsim.render.groundtruth import pixel_centre_rays
    from ledsim.render.outputs import camera_params

    win = thirds[2]
    params = camera_params(thirds[4], ["hb"])
    w, h = params["width"], params["height"]
    ray = pixel_centre_rays(win.loaded.sensor, w, h)
    o, d = np.array(ray.o).reshape(3, -1).T, np.array(ray.d).reshape(3, -1).T
    w2c = np.asarray(params["world_to_camera"])
    cam = (o + 9.1 * d) @ w2c[:3, :3].T + w2c[:3, 3]
    j, i = np.divmod(np.arange(w * h), w)
    for key, shift in (("K", 0.5), ("K_opencv", 0.0)):
        uvw = cam @ np.asarray(params[key]).T
        assert np.abs(uvw[:, 0] / uvw[:, 2] - (i + shift)).max() < 1e-3, key
        assert np.abs(uvw[:, 1] / uvw[:, 2] - (j + shift)).max() < 1e-3, key


def test_boxes_in_window_pixels(thirds):
    """Loose boxes (projected 3D boxes) of a window are the full frame's, shifted by the crop and scaled."""
    from ledsim.dataset.boxes import fallback_annotations

    w = Window.make(150, 50, 288, 162)              # also scale 1/3; the demo's objects lie inside it
    _, full, _, rf, _ = thirds
    from ledsim.render import SceneRenderer
    from ledsim.render.renderer import RenderSettings

    win = SceneRenderer(str(SCENES / "demo_street.xml"), full.rig, RenderSettings(spp=1, window=w), lamps=full.lamps)
    rw = win.record([])
    bf = {b["instance"]: b for b in fallback_annotations(rf)["bounding_box_2d_loose"]["boxes"]}
    bw = {b["instance"]: b for b in fallback_annotations(rw)["bounding_box_2d_loose"]["boxes"]}
    (left, top), s = w.crop_offset, 1 / 3
    inside = [k for k, b in bf.items() if b["x_min"] > left and b["x_max"] < left + 150
              and b["y_min"] > top and b["y_max"] < top + 150]
    assert len(inside) >= 4 and set(inside) <= set(bw)
    for k in inside:
        for key, off in (("x_min", left), ("x_max", left), ("y_min", top), ("y_max", top)):
            assert abs(bw[k][key] - (bf[k][key] - off) * s) < 0.008, (k, key)   # both rounded to 0.01
    tight = fallback_annotations(rw)["bounding_box_2d_tight"]
    assert tight["image"] == [50, 50] and all(b["x_max"] < 50 and b["y_max"] < 50 for b in tight["boxes"])


def test_colour_equals_box_downsampled_centre_crop():
    """flat_road under checker0.5, 192x108 and its 64 -> 32 window (scale 1/2). The window renders 4x
    the spp of the full frame, so each window pixel has as many samples as the 2x2 block it replaces:
    its error against a full render is then as large as that between two full renders (seeds differ)."""
    from ledsim.headlight import parse_illumination
    from ledsim.spectra import luminance

    w = Window.make(64, 32, 192, 108)
    full, win = _renderers(str(SCENES / "flat_road.xml"), 192, 108, w, 512, 2048, seeds=(1, 2), max_depth=2)
    ill = parse_illumination("checker0.5")
    left, top = w.crop_offset
    a, b = (luminance(box2(r.render(ill), top, left)) for r in full)
    y = luminance(win.render(ill))
    assert y.shape == (32, 32) and (y > 0).mean() > 0.08         # the pattern on the road (no ambient)
    bias = y.mean() / (0.5 * (a.mean() + b.mean())) - 1
    assert abs(bias) < 0.005, bias
    rms = lambda x: float(np.sqrt(np.mean(x ** 2)))  # noqa: E731
    floor = rms(a - b)
    assert floor > 0
    assert rms(y - a) < 1.5 * floor and rms(y - b) < 1.5 * floor
    # the same statistic sees a window one window pixel off
    shifted = luminance(box2(full[0].render(ill), top, left + 2))
    assert rms(y - shifted) > 1.5 * floor


def box2(img, top, left):
    """The 64x64 crop at (top, left), box-resized 2x2 to 32x32 (the protocol's resize at scale 1/2)."""
    return img[top:top + 64, left:left + 64].reshape(32, 2, 32, 2, 3).mean(axis=(1, 3))


# -- ledsim render --window ------------------------------------------------------------------------
def test_render_cli_window(tmp_path, capsys):
    from ledsim.cli import main
    from ledsim.io import read_exr, read_png

    out = tmp_path / "win"
    assert main(["render", str(SCENES / "demo_street.xml"), "-p", "checker0.5", "--out", str(out), "-q",
                 "--width", "192", "--height", "108", "--spp", "1", "--window", "64:32", "--no-preview"]) == 0
    for f in ("distance_to_image_plane.exr", "distance_to_camera.exr", "normals.exr", "headlight_uv.exr"):
        assert next(iter(read_exr(out / f).values())).shape[:2] == (32, 32), f
    for f in ("instance_segmentation.png", "semantic_segmentation.png", "checker0.5/ldr_color.png"):
        assert read_png(out / f).shape[:2] == (32, 32), f
    assert read_exr(out / "checker0.5/hdr_color.exr")["R"].shape == (32, 32)
    cam = json.loads((out / "camera_params.json").read_text())
    assert (cam["width"], cam["height"]) == (32, 32)
    assert cam["window"]["film"] == [96, 54] and cam["window"]["offset"] == [32, 11]
    assert cam["window"]["crop"] == 64 and cam["window"]["size"] == 32
    np.testing.assert_allclose(np.array(cam["K"])[:2, 2], [16, 16])
    np.testing.assert_allclose(cam["K"][0][0], cam["window"]["K_frame"][0][0] / 2)

    capsys.readouterr()
    assert main(["render", str(SCENES / "demo_street.xml"), "--out", str(tmp_path / "bad"), "-q",
                 "--width", "192", "--height", "108", "--window", "64:30"]) == 2
    err = capsys.readouterr().err.strip()
    assert err.count("\n") == 0 and "size 32 works" in err and not (tmp_path / "bad").exists()
    assert main(["render", str(SCENES / "demo_street.xml"), "--out", str(tmp_path / "bad"), "--window", "x"]) == 2
    assert "CROP:SIZE" in capsys.readouterr().err


# -- the dataset's [window] --------------------------------------------------------------------------
BASE = 'seed = 3\nframes_per_map = 1\nwidth = 192\nheight = 108\nspp = 1\n'
MAP = '[[maps]]\nname = "hw"\nsplit = "val"\nmap = "highway"\n'


def _cfg(tmp_path, text, name="c.toml"):
    p = tmp_path / name
    p.write_text(text)
    return p


def test_config_window_and_fingerprint(tmp_path):
    pytest.importorskip("ledsim.scenes.frame")
    from ledsim.dataset import load_config

    plain = load_config(_cfg(tmp_path, BASE + MAP))
    win = load_config(_cfg(tmp_path, BASE + "[window]\ncrop = 64\nsize = 32\n" + MAP))
    other = load_config(_cfg(tmp_path, BASE + "[window]\ncrop = 96\nsize = 32\n" + MAP))
    assert plain.window is None and "window" not in plain.to_json()   # older datasets keep their fingerprint
    assert win.window == Window.make(64, 32, 192, 108) and win.to_json()["window"] == {"crop": [64, 64], "size": [32, 32]}
    assert len({plain.fingerprint(), win.fingerprint(), other.fingerprint()}) == 3
    paper = load_config(_cfg(tmp_path, "[window]\n" + MAP))           # defaults: the paper's 640 -> 320 of 1920x1080
    assert paper.window.film == (960, 540)
    for bad, needle in (("[window]\ncrop = 64\nsize = 30\n", "size 32 works"),
                        ("[window]\ncrop = 64\nside = 32\n", "[window] must be a table"),
                        ("window = 64\n", "[window] must be a table"),
                        ("[window]\ncrop = 200\nsize = 100\n", "larger than the 192x108 frame")):
        with pytest.raises(LedsimError) as e:
            load_config(_cfg(tmp_path, BASE + bad + MAP))
        assert needle in str(e.value) and "\n" not in str(e.value)


def test_windowed_dataset_every_modality_and_resume_refused(tmp_path, capsys):
    pytest.importorskip("ledsim.scenes.frame")
    from ledsim.cli import main
    from ledsim.dataset import generate, load_config, verify
    from ledsim.io import read_exr, read_png

    root = tmp_path / "ds"
    cfg = _cfg(tmp_path, BASE + "[window]\ncrop = 64\nsize = 32\n" + MAP)
    s = generate(load_config(cfg), root, workers=1, progress=False, log=lambda m: None)
    assert s.complete, s.text()
    assert verify(root) == ([], 1)
    base = root / "Pattern/val/hw"
    for mod in ("ldr_color", "semantic_segmentation", "instance_segmentation"):
        assert read_png(base / mod / "0.png").shape[:2] == (32, 32), mod
    for mod in ("hdr_color", "distance_to_image_plane", "distance_to_camera", "normals", "headlight_uv"):
        assert next(iter(read_exr(base / mod / "0.exr").values())).shape[:2] == (32, 32), mod
    cam = json.loads((base / "camera_params/0.json").read_text())
    assert cam["window"]["film"] == [96, 54] and (cam["width"], cam["height"]) == (32, 32)
    for mod in ("bounding_box_2d_tight", "bounding_box_2d_loose"):
        ann = json.loads((base / mod / "0.json").read_text())
        assert ann["camera"]["width"] == 32 and ann["camera"]["K"] == cam["K"] and ann["data"]
        for b in ann["data"]:
            assert 0 <= b["x_min"] <= b["x_max"] <= 32 and 0 <= b["y_min"] <= b["y_max"] <= 32, b

    other = _cfg(tmp_path, BASE + "[window]\ncrop = 96\nsize = 32\n" + MAP, "other.toml")
    capsys.readouterr()
    assert main(["dataset", "generate", str(other), "--out", str(root), "--no-progress"]) == 2
    assert "different config" in capsys.readouterr().err

"""The differentiable pattern image (led_depth/pattern_image.py) against ledsim itself.

- T_P (LensOperator) against the numpy projector texture (HDTextureGrid), float rounding.
- image(P) against true ledsim renders of the same P (written as an ``image:`` EXR pattern), on the
  demo street and a procedural frame at 64x36: same seed -> the same estimator (mean bias < 0.5 %,
  per pixel float rounding); other seeds -> its error is the noise floor of two true renders.
- Gradients: autograd against central differences (exact for an affine map, up to rounding).
"""
from __future__ import annotations

import numpy as np
import pytest
import torch

from ledsim_testing import SCENES
from ledsim.headlight import LensModel, module_preset, parse_illumination, pattern_matrix
from ledsim.render import RigLamps, SceneRenderer
from ledsim.render.relight import capture_hd
from ledsim.render.renderer import RenderSettings
from ledsim.rig import Rig
from ledsim.spectra import luminance
from led_depth.errors import LedDepthError
from led_depth.learned_pattern import emission_of, write_pattern
from led_depth.pattern_image import LensOperator, PatternCapture, PatternImage, bilinear_taps

W, H = 64, 36


def _rig():
    return Rig.load(None).with_camera(width=W, height=H, fov_h_deg=120.0)


@pytest.fixture(scope="module")
def lamps():
    return RigLamps(_rig())


@pytest.fixture(scope="module")
def lens(lamps):
    return LensOperator(lamps)


def _random_control(seed=3):
    """Every pixel its own value: smooth blobs plus per-pixel noise, within [0, 1]."""
    rng = np.random.default_rng(seed)
    rows, cols = module_preset("nsdd").shape
    yy, xx = np.mgrid[0:rows, 0:cols]
    smooth = 0.5 + 0.4 * np.sin(xx / 5.0 + rng.random() * 6) * np.cos(yy / 3.0)
    return np.clip(smooth + 0.1 * rng.standard_normal((rows, cols)), 0, 1).astype(np.float32)


@pytest.mark.parametrize("spec", ["checker0.5", "full", "random"])
def test_lens_operator_equals_numpy_texture(lamps, lens, spec):
    p = _random_control() if spec == "random" else pattern_matrix(spec, lamps.module)
    ref = lamps.hd_grid.texture(emission_of(p, lamps)).texels
    got = lens.texels(torch.as_tensor(p)).numpy()
    assert got.shape == ref.shape and ref.max() > 1e4
    assert np.abs(got - ref).max() <= 1e-5 * ref.max()


def test_lens_operator_ideal_lens_has_no_blur():
    """The ideal lens (no blur, no floor, no colour): one level, T_P is the pixel footprints. A
    small module (16 x 6 px over 4 x 1.5 deg): without blur the texture is 0.01 deg fine."""
    module = module_preset("nsdd").with_(cols=16, rows=6, fov_h_deg=4.0, fov_v_deg=1.5,
                                         lens=LensModel.preset("ideal"))
    lamps = RigLamps(_rig(), module=module)
    p = np.random.default_rng(5).random(module.shape).astype(np.float32)
    lens = LensOperator(lamps)
    assert lens.blur_v.shape[0] == 1
    ref = lamps.hd_grid.texture(emission_of(p, lamps)).texels
    got = lens.texels(torch.as_tensor(p)).numpy()
    assert np.abs(got - ref).max() <= 1e-5 * ref.max()


def test_bilinear_taps_match_hand_values():
    """uv (0.5, 0.5) on a 2 x 4 texture: x = 1.5, y = 0.5 -> texels (0,1), (0,2), (1,1), (1,2) at
    a quarter each; uv (0, 0) is clamped to texel 0."""
    idx, wts = bilinear_taps(np.array([[0.5, 0.5], [0.0, 0.0]], np.float32), (2, 4))
    assert idx[0].tolist() == [1, 2, 5, 6] and np.allclose(wts[0], 0.25)
    assert idx[1].tolist() == [0, 0, 0, 0] and np.isclose(wts[1].sum(), 1.0)


def test_wrong_control_shape_is_one_error(lens):
    with pytest.raises(LedDepthError, match=r"\(28, 131\) control matrix"):
        lens.texels(torch.zeros(28, 131))


def _scene(name):
    if name == "procedural":
        from ledsim.scenes.frame import generate_frame

        return generate_frame("urban_grid", 2, 0)
    return SCENES / name


@pytest.fixture(scope="module", params=["demo_street.xml", "procedural"])
def frame(request, lamps, tmp_path_factory):
    """A renderer of the frame, its capture at the ego seed and a random P as an image: pattern."""
    r = SceneRenderer(_scene(request.param), _rig(), RenderSettings(spp=16, ambient_lux=0.5), lamps=lamps)
    p = _random_control()
    spec = write_pattern(tmp_path_factory.mktemp("p") / "p.exr", p, lamps.module)
    return r, PatternCapture.from_hd_capture(capture_hd(r)), p, parse_illumination(spec)


def test_image_pattern_file_projects_exactly_p(frame, lamps):
    _r, _cap, p, ill = frame
    assert np.array_equal(pattern_matrix(ill.pattern, lamps.module), p)


def test_image_equals_true_render_at_the_same_seed(frame, lens, tmp_path):
    r, cap, p, ill = frame
    true = r.render_ego(ill)
    img = PatternImage(cap, lens)(torch.as_tensor(p)).numpy()
    lum = luminance(true)
    assert (lum > 0).mean() > 0.05                      # the module lights a good part of the frame
    assert abs(luminance(img).mean() / lum.mean() - 1) < 0.005
    assert np.abs(img - true).max() <= 1e-5 * true.max()
    cap.save(tmp_path / "c.npz")                         # the capture survives its file
    again = PatternImage(PatternCapture.load(tmp_path / "c.npz"), lens)(torch.as_tensor(p)).numpy()
    assert np.array_equal(again, img)


def test_image_error_is_the_noise_floor_at_other_seeds(frame, lens):
    """The capture at seed a against true renders at b: |diff| as large as between true renders at
    b and c, no larger (mean over lit pixels and the 90th percentile, within 1.5x)."""
    r, _cap, p, ill = frame
    img = PatternImage(PatternCapture.from_hd_capture(capture_hd(r, seed=21)), lens)(torch.as_tensor(p)).numpy()
    true_b, true_c = (luminance(r.render_ego(ill, seed=s)) for s in (22, 23))
    lit = true_b > 0
    ours, floor = np.abs(luminance(img) - true_b)[lit], np.abs(true_c - true_b)[lit]
    assert ours.mean() <= 1.5 * floor.mean()
    assert np.percentile(ours, 90) <= 1.5 * np.percentile(floor, 90)


def test_gradient_matches_central_differences(frame, lamps):
    """d(sum of image x a fixed random map)/dP by autograd vs central differences, in float64, for
    a few pixels of P (lit ones and one the camera cannot see)."""
    r, cap, p, _ill = frame
    lens64 = LensOperator(lamps, dtype=torch.float64)
    image = PatternImage(cap, lens64)
    probe = torch.as_tensor(np.random.default_rng(1).random((H, W, 3)))
    x = torch.as_tensor(p, dtype=torch.float64).requires_grad_()
    (image(x) * probe).sum().backward()
    grad = x.grad.numpy()
    assert np.abs(grad).max() > 0
    picks = [np.unravel_index(np.argmax(np.abs(grad)), grad.shape), (14, 66), (0, 0), (27, 131)]
    eps = 1e-3
    for rc in picks:
        d = torch.zeros_like(x)
        d[rc] = eps
        with torch.no_grad():
            fd = float(((image(x + d) - image(x - d)) * probe).sum()) / (2 * eps)
        assert abs(fd - grad[rc]) <= 1e-6 * np.abs(grad).max() + 1e-9, rc


def test_capture_of_another_module_is_refused(frame, lens):
    _r, cap, _p, _ill = frame
    shape = (cap.texture_shape[0] + 1, cap.texture_shape[1])
    other = PatternCapture(cap.pixels, cap.weight, cap.uv, cap.spp, cap.width, cap.height, shape, cap.seed)
    with pytest.raises(LedDepthError, match="another module or rig"):
        PatternImage(other, lens)


def test_not_a_capture_file_is_one_error(tmp_path):
    bad = tmp_path / "x.npz"
    bad.write_bytes(b"not a zip")
    with pytest.raises(LedDepthError, match="not a pattern capture"):
        PatternCapture.load(bad)


def test_write_pattern_refuses_bad_values(tmp_path, lamps):
    p = np.full(lamps.module.shape, 0.5, np.float32)
    for bad, what in ((p * 3, "within"), (np.full_like(p, np.nan), "finite"), (p[:, :10], "control matrix")):
        with pytest.raises(LedDepthError, match=what):
            write_pattern(tmp_path / "p.exr", bad, lamps.module)
    assert not (tmp_path / "p.exr").exists()

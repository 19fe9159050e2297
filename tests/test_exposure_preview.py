"""A single render's exposure (--exposure fixed | auto) and the preview figures."""
import json
from pathlib import Path

import numpy as np
import pytest

from ledsim.errors import LedsimError
from ledsim.render.exposure import AUTO_PERCENTILE, Exposure, describe, metered_white, parse_exposure
from ledsim.render.preview import MIN_PANEL_WIDTH_PX

REPO = Path(__file__).resolve().parents[1]


def grey(values, shape) -> np.ndarray:
    """An (H, W, 3) image whose luminance is ``values`` (R = G = B)."""
    v = np.asarray(values, np.float32).reshape(shape)
    return np.stack([v, v, v], -1)


@pytest.mark.parametrize("text, white", [("auto", None), ("AUTO", None), ("5", 5.0), ("29.5", 29.5), ("1e-3", 1e-3)])
def test_parse_exposure(text, white):
    assert parse_exposure(text) == Exposure(white)


@pytest.mark.parametrize("text", ["0", "-1", "nan", "inf", "-inf", "", "bright", "5cd"])
def test_bad_exposure_is_a_one_line_error(text):
    with pytest.raises(LedsimError, match="--exposure") as exc:
        parse_exposure(text)
    assert "\n" not in str(exc.value)


def test_auto_white_is_the_percentile_of_the_lit_pixels():
    """A 10x20 image, the left 10 columns lit: luminances 1..100 there; unlit pixels at
    1000 cd/m^2 (a street lamp) must not count. Numpy's linear percentile 90 of 1..100 is
    1 + 0.90 * 99 = 90.1 by hand."""
    assert AUTO_PERCENTILE == 90.0
    lit = np.zeros((10, 20), bool)
    lit[:, :10] = True
    lum = np.full((10, 20), 1000.0)
    lum[lit] = np.arange(1, 101)
    white, region = metered_white(grey(lum, (10, 20)), lit, 5.0)
    assert white == 90.1 and region == "hd_module_field"   # stated to 6 digits, as used
    assert describe({"hb": white}, {"hb": region}) == {"mode": "auto", "percentile": 90.0,
                                                       "white_cd_m2": {"hb": 90.1}, "metered": {"hb": "hd_module_field"}}


def test_auto_white_without_lit_pixels_meters_the_whole_image_and_a_black_image_keeps_the_fallback():
    img = grey(np.arange(1, 101), (10, 10))
    none = np.zeros((10, 10), bool)
    assert metered_white(img, none, 5.0) == (pytest.approx(90.1, rel=1e-6), "all_pixels")
    assert metered_white(np.zeros((10, 10, 3)), none, 5.0) == (5.0, "fallback_black_image")


def test_roi_rectangle_is_the_papers_box_in_the_full_frame():
    """mask[165:210, 20:270] of the 320 output = full-frame x 680-1180, y 550-640 at 1920x1080."""
    from ledsim.render.preview import roi_rectangle

    r = roi_rectangle(1080, 1920, windowed=False)
    assert (r.get_x(), r.get_y()) == pytest.approx((680, 550))
    assert (r.get_x() + r.get_width(), r.get_y() + r.get_height()) == pytest.approx((1180, 640))
    w = roi_rectangle(320, 320, windowed=True)
    assert (w.get_x(), w.get_y(), w.get_width(), w.get_height()) == pytest.approx((20, 165, 250, 45))


def test_roi_crop_is_the_box_in_whole_pixels():
    """The magnified row cuts the same box: 1920x1080 -> rows 550-640, columns 680-1180 (90 x 500
    px); a 320 window -> mask[165:210, 20:270] itself; a tiny image still gives a pixel."""
    from ledsim.render.preview import roi_crop

    frame = np.arange(1080 * 1920).reshape(1080, 1920)
    crop = roi_crop(frame, windowed=False)
    assert crop.shape == (90, 500) and crop[0, 0] == frame[550, 680] and crop[-1, -1] == frame[639, 1179]
    window = np.arange(320 * 320).reshape(320, 320)
    assert np.array_equal(roi_crop(window, windowed=True), window[165:210, 20:270])
    assert roi_crop(np.zeros((4, 4)), windowed=True).shape == (1, 4)


def test_depth_colours_and_titles():
    from matplotlib import colormaps

    from ledsim.render.preview import depth_rgb, illumination_title

    rgb = depth_rgb(np.array([[0.5, 100.0, np.inf]], np.float32))
    assert rgb[0, 0].tolist() == list(colormaps["turbo_r"](0.0, bytes=True)[:3])
    assert rgb[0, 1].tolist() == list(colormaps["turbo_r"](1.0, bytes=True)[:3])
    assert rgb[0, 2].tolist() == [0, 0, 0]
    assert illumination_title("checker0.5+lb") == "HD pattern checker0.5 + low beams"
    assert illumination_title("hb") == "high beams"


def test_wall_render_auto_exposure_shows_the_checker(tmp_path):
    """The README's wall at 20 m: under auto exposure the lit cells are not all white and the dark
    cells stay dark; camera_params.json records the white point and how it was metered; a fixed
--exposure 29 is recorded as the white point alone, as in a dataset's files."""
    from ledsim.cli import main
    from ledsim.io import read_exr, read_png

    out = tmp_path / "wall20"   # 2 deg cells: 4 pixels at this size
    assert main(["render", str(REPO / "scenes" / "wall.xml"), "-D", "distance=20", "-p", "checker2.0",
                 "--width", "240", "--height", "135", "--spp", "4", "-q", "--out", str(out)]) == 0
    params = json.loads((out / "camera_params.json").read_text())
    assert params["exposure"]["mode"] == "auto" and params["exposure"]["metered"] == {"checker2.0": "hd_module_field"}
    assert "exposure_white_cd_m2" not in params   # each image's own, in "exposure"
    white = params["exposure"]["white_cd_m2"]["checker2.0"]
    lit = read_exr(out / "headlight_uv.exr")["visible"] > 0
    hdr = read_exr(out / "checker2.0" / "hdr_color.exr")
    lum = 0.2126 * hdr["R"] + 0.7152 * hdr["G"] + 0.0722 * hdr["B"]
    assert white == pytest.approx(np.percentile(lum[lit], 90), rel=1e-5)
    ldr = read_png(out / "checker2.0" / "ldr_color.png")[..., 1]
    assert (ldr[lit] == 255).mean() < 0.15                      # the brightest tenth; before: 100 % white
    assert (ldr[lit] < 96).mean() > 0.15 and (ldr[lit] > 160).mean() > 0.3   # off and on cells both there
    preview = read_png(out / "preview.png")
    assert preview.shape[1] > 2 * 240 and preview.shape[0] > 135   # two panels, titles and colour bars
    roi_row = MIN_PANEL_WIDTH_PX * 45 / 250   # the magnified ROI row under them, 360 px wide
    assert preview.shape[0] > MIN_PANEL_WIDTH_PX * 135 / 240 + roi_row

    fixed = tmp_path / "fixed"
    assert main(["render", str(REPO / "scenes" / "wall.xml"), "-D", "distance=20", "-p", "checker0.5",
                 "--width", "48", "--height", "27", "--spp", "1", "--exposure", "29", "--no-preview", "-q",
                 "--out", str(fixed)]) == 0
    params = json.loads((fixed / "camera_params.json").read_text())
    assert "exposure" not in params and params["exposure_white_cd_m2"] == 29.0   # fixed: as a dataset's


def test_bad_exposure_on_the_command_line_exits_2_before_rendering(tmp_path, capsys):
    from ledsim.cli import main

    out = tmp_path / "never"
    assert main(["render", str(REPO / "scenes" / "wall.xml"), "--exposure", "-3", "--out", str(out)]) == 2
    assert "--exposure" in capsys.readouterr().err and not out.exists()

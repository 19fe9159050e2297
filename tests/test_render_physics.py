"""ledsim render against physics: L = rho * I * cos(i) / (pi r^2), cell = d * tan(cell angle), exact depth."""
import numpy as np
import pytest

from ledsim_testing import PHOTOMETRY, SCENES, write_rig
from ledsim.headlight import parse_illumination
from ledsim.photometry import load_photometry
from ledsim.render import RenderSettings, SceneRenderer
from ledsim.rig import MITSUBA_FROM_OPENCV, Rig
from ledsim.spectra import luminance


def world_points(renderer, gt):
    """World position seen at each pixel centre, from the pinhole model and the z-depth."""
    cam = renderer.rig.camera
    K = cam.intrinsics()
    ys, xs = np.mgrid[0:cam.height, 0:cam.width] + 0.5
    rays = np.stack([(xs - K[0, 2]) / K[0, 0], (ys - K[1, 2]) / K[1, 1], np.ones_like(xs)], -1)
    c2w = renderer.loaded.camera_to_world @ MITSUBA_FROM_OPENCV
    return c2w[:3, 3] + (rays @ c2w[:3, :3].T) * gt.depth_z[..., None]


def analytic_luminance(renderer, gt, lamp, rho, normal, photometry):
    """rho / pi * I(direction) * cos(i) / r^2 for the named lamp."""
    p = world_points(renderer, gt)
    to_world = renderer.lamp_to_world[lamp]
    r = p - to_world[:3, 3]
    dist = np.linalg.norm(r, axis=-1)
    cos_i = np.clip(-(r @ np.asarray(normal, float)) / dist, 0, None)
    local = r @ to_world[:3, :3]                     # projector axes: x left, y up, z forward
    h = np.degrees(np.arctan2(-local[..., 0], local[..., 2]))
    v = np.degrees(np.arctan2(local[..., 1], np.hypot(local[..., 0], local[..., 2])))
    return rho / np.pi * photometry.intensity_hv(h, v) * cos_i / dist**2


@pytest.fixture(scope="module")
def uniform_rig(tmp_path_factory, uniform_ies):
    path = tmp_path_factory.mktemp("rig") / "rig.toml"
    return Rig.load(write_rig(path, width=48, height=27, fov=50.0, hd_photometry=str(uniform_ies),
                              lamps={"high_beam_left": (str(uniform_ies), (1.0, 0.7, -0.6))}))


@pytest.mark.parametrize("distance", [10.0, 20.0])
def test_wall_luminance_inverse_square(uniform_rig, uniform_ies, distance):
    r = SceneRenderer(SCENES / "wall.xml", uniform_rig, RenderSettings(spp=4, max_depth=2),
                      scene_params={"distance": distance})
    img = r.render(parse_illumination("hb"))
    gt = r.ground_truth()
    expected = analytic_luminance(r, gt, "high_beam_left", 0.8, (-1, 0, 0), load_photometry(uniform_ies))
    ratio = luminance(img) / expected
    assert np.median(ratio) == pytest.approx(1.0, abs=0.02)
    # and the luminance itself falls as 1/r^2: twice the distance, a quarter of the light
    centre = float(np.median(luminance(img)[10:17, 20:28]))
    assert centre == pytest.approx(0.8 / np.pi * 10000 / (distance - 1.0) ** 2, rel=0.03)


def lamp_angles(renderer, gt, lamp):
    """Type-A (H, V) in degrees of the direction from the lamp to each pixel's wall point."""
    local = (world_points(renderer, gt) - renderer.lamp_to_world[lamp][:3, 3]) @ renderer.lamp_to_world[lamp][:3, :3]
    return (np.degrees(np.arctan2(-local[..., 0], local[..., 2])),
            np.degrees(np.arctan2(local[..., 1], np.hypot(local[..., 0], local[..., 2]))))


def test_hd_full_pattern_reproduces_its_photometry_file_on_a_wall(tmp_path):
    """Pattern `full` is the module's photometry file (its measured full-on output through the
    lens): no vignetting or blur edge loss on top.  The old model was 4.3 % low in the median and
    7 % low at 14-16.5 deg."""
    from ledsim.headlight import module_preset
    from ledsim.rig import HD_MODULE

    rig = Rig.load(write_rig(tmp_path / "rig.toml", width=96, height=54, fov=50.0, hd_offset=(0.0, 0.0, -0.3)))
    r = SceneRenderer(SCENES / "wall.xml", rig, RenderSettings(spp=4, max_depth=2), scene_params={"distance": 10})
    img, gt = r.render(parse_illumination("full")), r.ground_truth()
    base = load_photometry(module_preset("nsdd").base_photometry)
    ratio = luminance(img) / analytic_luminance(r, gt, HD_MODULE, 0.8, (-1, 0, 0), base)
    h, v = lamp_angles(r, gt, HD_MODULE)
    inside = (np.abs(h) < 16.5) & (np.abs(v) < 3.0)       # clear of the blurred field edge
    edge = inside & (np.abs(h) > 14.0)
    assert inside.sum() > 500 and edge.sum() > 60
    assert np.median(ratio[inside]) == pytest.approx(1.0, abs=0.01)
    assert np.median(ratio[edge]) == pytest.approx(1.0, abs=0.01)
    assert np.percentile(np.abs(ratio[inside] - 1), 90) < 0.03   # 4 spp over a pixel vs its centre


def test_road_luminance_at_grazing_incidence(tmp_path, uniform_ies):
    rig = Rig.load(write_rig(tmp_path / "rig.toml", width=64, height=36, fov=60.0, hd_photometry=str(uniform_ies),
                             lamps={"high_beam_left": (str(uniform_ies), (0.0, 0.0, -0.75))}))
    rig = rig.with_camera(pitch_deg=-10.0)
    r = SceneRenderer(SCENES / "flat_road.xml", rig, RenderSettings(spp=4, max_depth=2))
    img, gt = r.render(parse_illumination("hb")), r.ground_truth()
    expected = analytic_luminance(r, gt, "high_beam_left", 0.1, (0, 0, 1), load_photometry(uniform_ies))
    road = np.isfinite(gt.depth_z) & (gt.depth_z > 3)
    cos_i = 0.65 / gt.depth_radial[road]  # lamp 0.65 m above the road: incidence well past 80 deg far away
    assert np.min(cos_i) < 0.1
    assert np.median(luminance(img)[road] / expected[road]) == pytest.approx(1.0, abs=0.02)


def test_asymmetric_lamp_lands_the_right_way_round(tmp_path, uniform_ies):
    """A lamp brighter to the right (H > 0) and upward (V > 0): a mirrored texture would fail."""
    from ledsim.photometry import write_ies

    h, v = np.arange(-40, 40.1, 1.0), np.arange(-25, 25.1, 1.0)
    ramp = 6000 + 100 * h[:, None] + 60 * v[None, :]
    ies = write_ies(tmp_path / "ramp.ies", h, v, ramp)
    rig = Rig.load(write_rig(tmp_path / "rig.toml", width=64, height=36, fov=60.0, hd_photometry=str(uniform_ies),
                             lamps={"high_beam_left": (str(ies), (0.0, 0.7, -0.65))}))
    r = SceneRenderer(SCENES / "wall.xml", rig, RenderSettings(spp=4, max_depth=2), scene_params={"distance": 12})
    img, gt = r.render(parse_illumination("hb")), r.ground_truth()
    expected = analytic_luminance(r, gt, "high_beam_left", 0.8, (-1, 0, 0), load_photometry(ies))
    ratio = luminance(img) / expected
    assert np.percentile(np.abs(ratio - 1), 90) < 0.02


def test_low_beam_cut_off_keeps_light_below_the_horizon(tmp_path, uniform_ies):
    low = PHOTOMETRY / "low_beam_r112.ies"
    rig = Rig.load(write_rig(tmp_path / "rig.toml", width=64, height=36, fov=30.0, hd_photometry=str(uniform_ies),
                             lamps={"low_beam_left": (str(low), (0.0, 0.0, 0.0))}))
    r = SceneRenderer(SCENES / "wall.xml", rig, RenderSettings(spp=4, max_depth=2), scene_params={"distance": 25})
    img, gt = r.render(parse_illumination("lb")), r.ground_truth()
    expected = analytic_luminance(r, gt, "low_beam_left", 0.8, (-1, 0, 0), load_photometry(low))
    lit = expected > 0.05 * expected.max()
    assert np.median(luminance(img)[lit] / expected[lit]) == pytest.approx(1.0, abs=0.02)
    Y = luminance(img)
    left_above, right_above = Y[10:17, :24].mean(), Y[10:17, 40:].mean()  # 0.4-3 deg up
    assert right_above > 2 * left_above    # the 15 deg rise of the cut-off is on the right
    assert Y[:17].mean() < 0.2 * Y[19:].mean()


def checker_cell_m(profile, metres_per_px):
    """Mean distance between light/dark transitions of a blurred checker profile."""
    from scipy.ndimage import gaussian_filter1d

    rel = profile / gaussian_filter1d(profile, 24, mode="nearest") - 1.0
    crossings = np.nonzero(np.diff(np.sign(rel)) != 0)[0]
    return np.mean(np.diff(crossings)) * metres_per_px


@pytest.mark.parametrize("distance", [10.0, 100.0])
def test_projected_checker_cell_is_d_tan_angle(tmp_path, distance):
    """Paper Fig. 2: cells grow with distance, 0.5 deg cells measure d * tan(0.5 deg) on a wall."""
    # A narrow camera at the lamp's height looks at the wall; the HD module (default base photometry
    # and lens) sits 0.5 m below it, aimed straight ahead.
    fov = 8.0
    rig = Rig.load(write_rig(tmp_path / "rig.toml", width=160, height=160, fov=fov, hd_offset=(0.0, 0.0, -0.5)))
    r = SceneRenderer(SCENES / "wall.xml", rig, RenderSettings(spp=2, max_depth=2, seed=1),
                      scene_params={"distance": distance})
    Y = luminance(r.render(parse_illumination("checker0.5")))
    f = rig.camera.intrinsics()[0, 0]
    # the column through the centres of the cells right of the axis (H = +0.25 deg): going down it
    # crosses horizontal cell edges, which sit exactly every 0.5 deg (2 module rows)
    col = int(rig.camera.width / 2 + f * np.tan(np.radians(0.25)))
    profile = Y[:, col - 1:col + 2].mean(axis=1).astype(np.float64)
    lit = np.nonzero(profile > 0.2 * profile.max())[0]
    cell = checker_cell_m(profile[lit[0] + 4:lit[-1] - 4], distance / f)
    assert cell == pytest.approx(distance * np.tan(np.radians(0.5)), rel=0.05)


def test_zdepth_on_fronto_parallel_wall_is_its_distance(uniform_rig):
    r = SceneRenderer(SCENES / "wall.xml", uniform_rig, RenderSettings(spp=1), scene_params={"distance": 17.5})
    gt = r.ground_truth()
    assert np.allclose(gt.depth_z, 17.5, rtol=1e-6)
    # radial distance grows toward the corners as z / cos(angle to the axis)
    K = uniform_rig.camera.intrinsics()
    ys, xs = np.mgrid[0:27, 0:48] + 0.5
    radial = 17.5 * np.sqrt(1 + ((xs - K[0, 2]) / K[0, 0]) ** 2 + ((ys - K[1, 2]) / K[1, 1]) ** 2)
    assert np.allclose(gt.depth_radial, radial, rtol=1e-5)
    assert np.allclose(gt.normals, [0, 0, -1], atol=1e-5)   # facing the camera (OpenCV axes)
    assert np.all(gt.semantic == 4) and np.all(gt.instance == 1) and gt.instance_keys == {1: "wall.0"}


def test_k_opencv_projects_onto_the_pixel_whose_centre_ray_it_is(uniform_rig):
    """camera_params: a point on the ground-truth ray through pixel (i, j)'s centre projects with
    K_opencv to exactly (i, j), and with K to (i + 0.5, j + 0.5)."""
    from ledsim.render.groundtruth import pixel_centre_rays
    from ledsim.render.outputs import camera_params

    r = SceneRenderer(SCENES / "wall.xml", uniform_rig, RenderSettings(spp=1), scene_params={"distance": 12})
    params = camera_params(r.record([]), ["hb"])
    w, h = params["width"], params["height"]
    ray = pixel_centre_rays(r.loaded.sensor, w, h)
    o, d = np.array(ray.o).reshape(3, -1).T, np.array(ray.d).reshape(3, -1).T
    world = o + 7.3 * d                                             # any point along each ray
    w2c = np.asarray(params["world_to_camera"])
    cam = world @ w2c[:3, :3].T + w2c[:3, 3]
    for key, shift in (("K_opencv", 0.0), ("K", 0.5)):
        uvw = cam @ np.asarray(params[key]).T
        u, v = uvw[:, 0] / uvw[:, 2], uvw[:, 1] / uvw[:, 2]
        j, i = np.divmod(np.arange(w * h), w)
        assert np.max(np.abs(u - (i + shift))) < 1e-3 and np.max(np.abs(v - (j + shift))) < 1e-3
    assert np.allclose(np.asarray(params["K_opencv"])[:2, 2], [(w - 1) / 2, (h - 1) / 2])
    assert np.allclose(np.asarray(params["K"])[:2, 2], [w / 2, h / 2])


def test_default_pattern_on_flat_road_lands_in_roi():
    """Paper ROI: full-frame x 680-1180, y 550-640 (mask[165:210, 20:270] at 320x320)."""
    rig = Rig.load(None).with_camera(width=480, height=270)
    r = SceneRenderer(SCENES / "flat_road.xml", rig, RenderSettings(spp=2, max_depth=2))
    Y = luminance(r.render(parse_illumination("checker0.5")))
    lit = Y > 0.02 * Y.max()
    ys, xs = np.nonzero(lit)
    s = 480 / 1920
    inside = (xs >= 680 * s) & (xs <= 1180 * s) & (ys >= 550 * s) & (ys <= 640 * s)
    assert lit.sum() > 500 and inside.mean() > 0.95
    # and the GT's visibility mask agrees with where the light is (the lens blur spills a
    # little light past the matrix edge, which the mask - the matrix itself - leaves out)
    from scipy.ndimage import binary_dilation

    vis = r.ground_truth().headlight_visible > 0
    assert (lit & ~binary_dilation(vis, iterations=2)).sum() < 0.01 * lit.sum()

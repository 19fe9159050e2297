"""Glare at road users' eyes, the anti-glare mask and the road-projection check, against hand computations."""
import dataclasses

import numpy as np
import pytest

from ledsim.errors import LedsimError
from ledsim.road_glare import GlareTarget, RoadUser, eye_point, from_aabb, glare_report, glare_target, lamp_geometry
from ledsim.headlight import module_preset, parse_illumination
from ledsim.headlight.antiglare import MaskSpec, mask_matrix
from ledsim.headlight.lens import LensModel
from ledsim.rig import VEHICLE_FROM_MITSUBA_CAMERA, Rig

from ledsim_testing import SCENES


def _lamp_at(position):
    """Projector frame of a lamp at ``position`` aimed along world +x, level."""
    m = VEHICLE_FROM_MITSUBA_CAMERA.copy()
    m[:3, 3] = position
    return m


def test_known_lamp_value_inverse_square_and_angle(tmp_path):
    from ledsim.photometry import load_photometry, write_ies

    # I(H, V) = 2000 + 50 H + 20 V cd: linear, so the file's bilinear interpolant is exact
    h, v = np.arange(-20, 20.1, 5.0), np.arange(-10, 10.1, 5.0)
    hh, vv = np.meshgrid(h, v, indexing="ij")
    write_ies(tmp_path / "lin.ies", h, v, 2000 + 50 * hh + 20 * vv)
    p = load_photometry(tmp_path / "lin.ies")
    lamp = _lamp_at((1.0, 2.0, 0.5))
    # eyes 10 m and 20 m from the lamp at H = 5 deg (right, -y), V = 2 deg
    d = np.array([np.cos(np.radians(2)) * np.cos(np.radians(5)), -np.cos(np.radians(2)) * np.sin(np.radians(5)),
                  np.sin(np.radians(2))])
    eyes = np.array([1.0, 2.0, 0.5]) + np.outer([10.0, 20.0], d)
    users = [RoadUser(f"person.{i}", "person", tuple(e), (0.5, 0.5, 1.7), 0.0) for i, e in enumerate(eyes)]
    geo = lamp_geometry({"lamp": lamp}, {"lamp": lamp}, eyes)
    cd = {"lamp": p.intensity_hv(geo["lamp"]["h"], geo["lamp"]["v"])}
    rec = glare_report(users, [GlareTarget(e) for e in eyes], geo, {"lamp": np.array([True, True])}, cd, "test")
    for e, dist in zip(rec["eyes"], (10.0, 20.0)):
        lamp_rec = e["lamps"]["lamp"]
        assert lamp_rec["h_deg"] == pytest.approx(5.0, abs=1e-4) and lamp_rec["v_deg"] == pytest.approx(2.0, abs=1e-4)
        assert lamp_rec["intensity_cd"] == pytest.approx(2290.0, abs=1e-2)          # 2000 + 250 + 40
        assert lamp_rec["illuminance_lx"] == pytest.approx(2290.0 / dist**2, rel=1e-5)
        assert lamp_rec["distance_m"] == pytest.approx(dist, abs=1e-3)
        # angle from the axis: cos(theta) = cos V cos H
        assert lamp_rec["axis_angle_deg"] == pytest.approx(np.degrees(np.arccos(np.cos(np.radians(2)) * np.cos(np.radians(5)))), abs=1e-4)
    assert rec["eyes"][0]["illuminance_lx"] == pytest.approx(4 * rec["eyes"][1]["illuminance_lx"], rel=1e-5)
    # a person is not a driver: no B50L flag; 2290 cd at H 5, V 2 lies in zone III (> 625 cd)
    assert rec["eyes"][0]["exceeds"] == ["zone_III"]
    hidden = glare_report(users, [GlareTarget(e) for e in eyes], geo, {"lamp": np.array([False, True])}, cd, "test")
    assert hidden["eyes"][0]["intensity_cd"] == 0.0 and hidden["eyes"][0]["exceeds"] == []


def test_eye_points_by_hand():
    # oncoming car (heading -x): its driver sits 0.35 m to its own left = toward -y, 2.3 m behind its front
    car = RoadUser("car.0", "car", (50.0, 3.5, 0.725), (4.5, 1.8, 1.45), np.pi)
    np.testing.assert_allclose(eye_point(car), [50.05, 3.15, 1.08], atol=1e-9)
    person = RoadUser("person.0", "person", (10.0, -2.0, 0.875), (0.5, 0.6, 1.75), 0.3)
    np.testing.assert_allclose(eye_point(person), [10.0, -2.0, 0.936 * 1.75], atol=1e-9)
    assert eye_point(RoadUser("bicycle.0", "bicycle", (0, 0, 0.5), (1.8, 0.6, 1.0), 0.0)) is None


def test_heading_of_an_axis_aligned_box_from_its_lane():
    camera, forward = (0.0, 0.0, 1.4), (1.0, 0.0, 0.0)
    box = lambda cx, cy, lx=4.5, ly=1.8: ((cx - lx / 2, cy - ly / 2, 0.0), (cx + lx / 2, cy + ly / 2, 1.45))
    preceding = from_aabb("car.0", "car", *box(22.0, 0.0), camera, forward)          # the ego lane
    oncoming = from_aabb("car.1", "car", *box(50.0, 3.5), camera, forward)           # a lane to the left
    right = from_aabb("car.2", "car", *box(12.0, -2.65), camera, forward)            # parked on the right
    crossing = from_aabb("car.3", "car", *box(30.0, 6.0, 1.8, 4.5), camera, forward)  # across, left of us
    assert (preceding.yaw, oncoming.yaw, right.yaw) == (0.0, pytest.approx(np.pi), 0.0)
    assert crossing.yaw == pytest.approx(-np.pi / 2) and crossing.size == pytest.approx((4.5, 1.8, 1.45))
    assert not preceding.yaw_known
    # the camera looking -y: a box at x = +3.5 (to its left) oncoming, heading +y toward the camera
    turned = from_aabb("car.4", "car", *box(3.5, -40.0, 1.8, 4.5), camera, (0.0, -1.0, 0.0))
    assert turned.yaw == pytest.approx(np.pi / 2)


def test_preceding_driver_sees_the_ego_in_the_mirror_oncoming_directly():
    ego = np.array([0.0, 0.0, 0.74])
    # heading away (+x), 22 m ahead in the ego lane: eye 2.3 m behind the front = x 22 + 2.25 - 2.3,
    # 0.35 m left = y 0.35; interior mirror 0.5 ahead, on the centreline, 0.15 up
    preceding = RoadUser("car.0", "car", (22.0, 0.0, 0.725), (4.5, 1.8, 1.45), 0.0)
    t = glare_target(preceding, ego)
    np.testing.assert_allclose(t.eye, [21.95, 0.35, 1.08], atol=1e-9)
    np.testing.assert_allclose(t.mirror, [22.45, 0.0, 1.23], atol=1e-9)
    assert t.view == "mirror" and t.mirror_to_eye_m == pytest.approx(np.sqrt(0.5**2 + 0.35**2 + 0.15**2))
    oncoming = RoadUser("car.1", "car", (22.0, 3.5, 0.725), (4.5, 1.8, 1.45), np.pi)
    o = glare_target(oncoming, ego)
    assert o.view == "direct" and o.mirror is None and o.mirror_to_eye_m == 0.0
    np.testing.assert_allclose(o.point, [22.05, 3.15, 1.08], atol=1e-9)   # heading -x: its left is -y
    # the same 1000 cd toward both (above B50L's 350): inverse square on a plane normal to the line
    # of sight (cosine 1) for the oncoming eye; the preceding driver's mirror image lies d + m away
    # and B50L (an oncoming driver's direct view) is not applied to it
    users, targets = [preceding, oncoming], [t, o]
    pts = np.array([x.point for x in targets])
    lamp = _lamp_at(ego)
    geo = lamp_geometry({"lamp": lamp}, {"lamp": lamp}, pts)
    rec = glare_report(users, targets, geo, {"lamp": np.array([True, True])},
                       {"lamp": np.full(len(pts), 1000.0)}, "test")
    d = np.linalg.norm(pts - ego, axis=1)
    back, front = rec["eyes"]
    assert back["view"] == "mirror" and back["illuminance_lx"] == pytest.approx(1000 / (d[0] + t.mirror_to_eye_m) ** 2, rel=1e-5)
    assert "B50L" not in back["exceeds"] and back["mirror_world"] == [22.45, 0.0, 1.23]
    assert front["view"] == "direct" and front["illuminance_lx"] == pytest.approx(1000 / d[1] ** 2, rel=1e-5)
    assert "B50L" in front["exceeds"] and "mirror_world" not in front


def test_mask_equals_hand_projected_box():
    module = dataclasses.replace(module_preset("nsdd"), lens=LensModel.preset("ideal"))
    # box 20-24 m ahead, 2 m wide and 1 m high centred on the lamp's axis; margin 0.5 deg:
    # H = +-(atan(1/20) + 0.5) = +-3.3624 deg -> columns (H + 17.5) / (35/132): 53.32 .. 78.68 -> 53..78
    # V = +-(atan(0.5/20) + 0.5) = +-1.9321 deg (the near top edge's middle) -> rows (3.5 - V) / 0.25: 6.27 .. 21.73 -> 6..21
    lo, hi = np.array([20.0, -1.0, -0.5]), np.array([24.0, 1.0, 0.5])
    corners = np.array([[x, y, z] for x in (lo[0], hi[0]) for y in (lo[1], hi[1]) for z in (lo[2], hi[2])])
    mask = mask_matrix(module, _lamp_at((0.0, 0.0, 0.0)), [corners], 0.5)
    want = np.zeros(module.shape, bool)
    want[6:22, 53:79] = True
    np.testing.assert_array_equal(mask, want)
    assert not mask_matrix(module, _lamp_at((0.0, 0.0, 0.0)), [corners - [30.0, 0, 0]], 0.5).any()  # behind


def test_mask_spec_grammar():
    ill = parse_illumination("checker1.0+mask0.8:car,person")
    assert ill.pattern == "checker1.0" and ill.mask == MaskSpec(0.8, ("car", "person"))
    assert parse_illumination("checker1.0+mask").mask == MaskSpec()
    assert parse_illumination("checker1.0").mask is None
    for bad in ("mask", "hb+mask", "checker1.0+mask:dog", "checker1.0+mask+mask", "checker1.0+maskx"):
        with pytest.raises(LedsimError):
            parse_illumination(bad)


def test_projection_check_flags_light_above_the_horizon():
    from ledsim.headlight import HeadlightEmission, pattern_matrix
    from ledsim.headlight.projection_rules import check_projection
    from ledsim.photometry import load_photometry

    rig = Rig.load(None)
    m = dataclasses.replace(module_preset("nsdd"), lens=LensModel.preset("ideal"))
    base = load_photometry(m.base_photometry)
    emission = lambda spec: HeadlightEmission(m, pattern_matrix(spec, m), base, (1.0, 1.0, 1.0))  # noqa: E731
    rep = check_projection(emission("full"), rig)
    # by hand: a lamp pitched p = -3 deg sends pixel centre (H, V) to the elevation
    # asin(sin V cos p + cos V cos H sin p); lit pixels above -0.57 deg break the road-area rule
    h, v = np.radians(m.pixel_centres()[0]), np.radians(m.pixel_centres()[1])
    p = np.radians(-3.0)
    elevation = np.degrees(np.arcsin(np.sin(v) * np.cos(p) + np.cos(v) * np.cos(h) * np.sin(p)))
    above = elevation > -0.57
    assert rep["rules"]["road_area"]["pixels"] == int(above.sum()) > 0
    assert rep["rules"]["road_area"]["rows"] == [0, int(np.nonzero(above.any(axis=1))[0].max())]
    assert not rep["passed"]
    dark_top = np.asarray(pattern_matrix("full", m)).copy()
    dark_top[:10] = 0
    ok = check_projection(HeadlightEmission(m, dark_top, base, (1.0, 1.0, 1.0)), rig)
    assert ok["rules"]["road_area"]["pixels"] == 0 and ok["rules"]["zone_III"]["pixels"] == 0


# -- with Mitsuba: shadow rays and the per-frame mask in the renderer ---------------------------------
CAR_XML = (SCENES / "oncoming_car.xml").read_text()
CAR_CORNERS = np.array([[x, y, z] for x in (47.75, 52.25) for y in (2.6, 4.4) for z in (0.0, 1.45)])


def _renderer(scene, preset="nsdd"):
    from ledsim.render import SceneRenderer
    from ledsim.render.renderer import RenderSettings

    rig = Rig.load(None).with_camera(width=32, height=18)
    if preset != "nsdd":
        hd = dataclasses.replace(rig.hd_module, preset=preset, photometry=module_preset(preset).base_photometry)
        rig = dataclasses.replace(rig, hd_module=hd)
    return SceneRenderer(scene, rig, RenderSettings(spp=1, max_depth=2))


@pytest.fixture(scope="module")
def car_renderer():
    return _renderer(SCENES / "oncoming_car.xml")


def test_oncoming_driver_glare_low_beam_by_hand(car_renderer):
    from ledsim.render.road_users import frame_glare

    rec = frame_glare(car_renderer, parse_illumination("lb"))
    (eye,) = rec["eyes"]
    assert eye["instance"] == "car.0" and eye["eye_world"] == [50.05, 3.15, 1.08]
    lamp = np.array([1.1565, 0.62, 1.4 - 0.66])            # low_beam_left: camera + offset
    rel = np.array([50.05, 3.15, 1.08]) - lamp
    d = np.linalg.norm(rel)
    h, v = -np.degrees(np.arctan2(rel[1], rel[0])), np.degrees(np.arcsin(rel[2] / d))
    left = eye["lamps"]["low_beam_left"]
    assert left["visible"] and left["distance_m"] == pytest.approx(d, abs=1e-3)   # its own body does not block
    i = float(car_renderer.photometry["low_beam_left"].intensity_hv(h, v))
    assert left["intensity_cd"] == pytest.approx(i, rel=1e-4)
    assert left["illuminance_lx"] == pytest.approx(i / d**2, rel=1e-4)
    assert sorted(eye["lamps"]) == ["low_beam_left", "low_beam_right"]
    assert eye["intensity_cd"] == pytest.approx(sum(x["intensity_cd"] for x in eye["lamps"].values()), abs=1e-2)


def test_occluded_eye_gets_nothing(tmp_path):
    from ledsim.render.road_users import frame_glare

    wall = ('<shape type="rectangle" id="wall.0"><transform name="to_world"><scale x="2" y="20"/>'
            '<rotate y="1" angle="-90"/><translate x="25" y="0" z="1"/></transform></shape>\n</scene>')
    (tmp_path / "walled.xml").write_text(CAR_XML.replace("</scene>", wall))
    rec = frame_glare(_renderer(tmp_path / "walled.xml"), parse_illumination("checker1.0+lb"))
    (eye,) = rec["eyes"]
    assert eye["intensity_cd"] == 0.0 and eye["illuminance_lx"] == 0.0 and eye["exceeds"] == []
    assert not any(lamp["visible"] for lamp in eye["lamps"].values())


def test_mask_drops_driver_glare_below_b50l_on_the_dmd_module():
    from ledsim.road_glare import B50L_CD
    from ledsim.headlight.antiglare import pixel_of_direction
    from ledsim.render.road_users import frame_glare, hd_emission
    from ledsim.rig import HD_MODULE

    r = _renderer(SCENES / "oncoming_car.xml", "dmd")
    plain = frame_glare(r, parse_illumination("full"))["eyes"][0]["lamps"][HD_MODULE]
    masked = frame_glare(r, parse_illumination("full+mask"))["eyes"][0]["lamps"][HD_MODULE]
    assert plain["intensity_cd"] > B50L_CD > masked["intensity_cd"]
    assert "B50L" in plain["exceeds"] and "B50L" not in masked["exceeds"]
    off = hd_emission(r, parse_illumination("full+mask")).control == 0
    np.testing.assert_array_equal(off, mask_matrix(r.module, r.lamp_to_world[HD_MODULE], [CAR_CORNERS], 0.6))
    u, w = pixel_of_direction(r.module, masked["h_deg"], masked["v_deg"])
    assert off[int(w), int(u)]                           # the driver's eye is behind switched-off pixels


def test_mask_on_nsdd_is_capped_by_the_contrast_floor(car_renderer):
    from ledsim.render.road_users import frame_glare
    from ledsim.rig import HD_MODULE

    plain = frame_glare(car_renderer, parse_illumination("full"))["eyes"][0]["lamps"][HD_MODULE]["intensity_cd"]
    masked = frame_glare(car_renderer, parse_illumination("full+mask"))["eyes"][0]["lamps"][HD_MODULE]["intensity_cd"]
    # every pixel within the blur of the eye's direction is off: what is left is the 4 % floor
    assert masked / plain == pytest.approx(car_renderer.module.lens.contrast_floor, rel=0.05)


def test_preceding_car_in_a_fixed_scene_gets_the_mirror_view():
    """oncoming_car.xml with the car moved into the ego lane: its axis-aligned box is inferred to
    drive the ego's way; the low beams reach its interior mirror, E = I / (d + m)^2, no B50L."""
    from ledsim.render import SceneRenderer
    from ledsim.render.renderer import RenderSettings
    from ledsim.render.road_users import frame_glare

    rig = Rig.load(None).with_camera(width=32, height=18)
    r = SceneRenderer(SCENES / "oncoming_car.xml", rig, RenderSettings(spp=1, max_depth=2),
                      scene_params={"distance": "20", "lateral": "0"})
    (eye,) = frame_glare(r, parse_illumination("lb"))["eyes"]
    assert eye["view"] == "mirror" and not eye["heading_known"]
    assert eye["eye_world"] == [19.95, 0.35, 1.08] and eye["mirror_world"] == [20.45, 0.0, 1.23]
    lamp = np.array([1.1565, 0.62, 1.4 - 0.66])            # low_beam_left: camera + offset
    rel = np.array([20.45, 0.0, 1.23]) - lamp
    d = np.linalg.norm(rel)
    h, v = -np.degrees(np.arctan2(rel[1], rel[0])), np.degrees(np.arcsin(rel[2] / d))
    left = eye["lamps"]["low_beam_left"]
    i = float(r.photometry["low_beam_left"].intensity_hv(h, v))
    assert left["visible"] and left["intensity_cd"] == pytest.approx(i, rel=1e-4)
    assert left["illuminance_lx"] == pytest.approx(i / (d + eye["mirror_to_eye_m"]) ** 2, rel=1e-4)
    assert "B50L" not in eye["exceeds"]

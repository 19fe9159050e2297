"""A frame's glare reports, vectorised over road users x lamps and cached per frame, against the
straightforward per-eye, per-lamp reference (tests/glare_reference.py)."""
import numpy as np
import pytest

from glare_reference import reference_frame_glare
from ledsim.headlight import parse_illumination

ILLUMINATIONS = ("hb", "checker1.0", "checker1.0+mask", "full+lb", "lb")
# the records round I to 3 decimals, E to 6, angles and positions to 4: float rounding of the
# fast path may move a value by one unit there
ROUNDING = {"intensity_cd": 1e-3, "max_intensity_cd": 1e-3, "distance_m": 1e-3,
            "illuminance_lx": 1e-6, "max_illuminance_lx": 1e-6}


def _renderer(map_name, index):
    from ledsim.render import SceneRenderer
    from ledsim.render.renderer import RenderSettings
    from ledsim.render.window import Window
    from ledsim.rig import Rig
    from ledsim.scenes import generate_frame

    rig = Rig.load("nsdd")
    window = Window.make(640, 32, rig.camera.width, rig.camera.height)
    return SceneRenderer(generate_frame(map_name, 0, index), rig, RenderSettings(spp=1, window=window))


def _assert_close(got, ref, path=""):
    if isinstance(ref, dict):
        assert sorted(got) == sorted(ref), path
        for k in ref:
            _assert_close(got[k], ref[k], f"{path}/{k}")
    elif isinstance(ref, list):
        assert len(got) == len(ref), path
        for i, (g, r) in enumerate(zip(got, ref)):
            _assert_close(g, r, f"{path}[{i}]")
    elif isinstance(ref, float) and not isinstance(got, bool):
        unit = ROUNDING.get(path.rsplit("/", 1)[-1].split("[")[0], 1e-4)
        assert got == pytest.approx(ref, rel=1e-6, abs=1.01 * unit), path
    else:
        assert got == ref, path


@pytest.fixture(scope="module")
def urban_frame():
    return _renderer("urban_grid", 0)


def test_frame_glare_equals_the_per_eye_reference(urban_frame):
    from ledsim.render.road_users import frame_glare

    illuminations = [parse_illumination(s) for s in ILLUMINATIONS]
    reference = reference_frame_glare(urban_frame, illuminations)
    for ill, ref in zip(illuminations, reference):
        _assert_close(frame_glare(urban_frame, ill), ref, ill.spec)
    # the frame holds what the comparison must cover: hidden and lit eyes, mirror and direct
    # views, flags, several lamps per eye
    lamps = [lamp for rec in reference for e in rec["eyes"] for lamp in e["lamps"].values()]
    views = {e["view"] for rec in reference for e in rec["eyes"]}
    assert len(reference[0]["eyes"]) >= 5 and views == {"direct", "mirror"}
    assert any(lamp["visible"] for lamp in lamps) and not all(lamp["visible"] for lamp in lamps)
    assert {"B50L", "zone_III"} <= {x for rec in reference for e in rec["eyes"] for x in e["exceeds"]}


def test_batched_shadow_rays_equal_one_lamp_at_a_time(urban_frame):
    """One batch for every lamp x eye, each ray from its own lamp, gives each lamp's own answer."""
    from glare_reference import reference_visible
    from ledsim.render.road_users import frame_eyes, visible_from

    eyes = frame_eyes(urban_frame)
    points = np.array([t.point for t in eyes.targets])
    own = [u.key for u in eyes.users]
    names = list(urban_frame.lamp_to_world)
    origins = np.array([urban_frame.lamp_to_world[n][:3, 3] for n in names])
    # every second ray from the other end of the rig: a batch of mixed origins
    mixed = np.where((np.arange(len(points)) % 2 == 0)[:, None], origins[0], origins[-1])
    want = np.where(np.arange(len(points)) % 2 == 0, reference_visible(urban_frame.loaded, origins[0], points, own),
                    reference_visible(urban_frame.loaded, origins[-1], points, own))
    np.testing.assert_array_equal(visible_from(urban_frame.loaded, mixed, points, own), want)
    for name, origin in zip(names, origins):
        np.testing.assert_array_equal(eyes.visible[name], reference_visible(urban_frame.loaded, origin, points, own))


def test_illuminations_of_a_frame_share_its_rays_and_later_frames_compile_none():
    """The shadow rays are traced once per frame (a second illumination launches no kernel), and
    a later frame's shadow rays reuse the first frame's kernel (nothing of a frame is compiled in)."""
    from ledsim.render.road_users import frame_eyes, frame_glare, scene_road_users
    from ledsim.render.variant import kernel_counts, kernels_between

    first = _renderer("highway", 0)
    if first.variant.startswith("scalar"):
        pytest.skip("kernel counts exist only in the JIT variants")
    frame_glare(first, parse_illumination("hb"))
    before = kernel_counts()
    frame_glare(first, parse_illumination("checker1.0"))
    assert kernels_between(before, kernel_counts())["launches"] == 0
    later = _renderer("highway", 1)
    scene_road_users(later)
    before = kernel_counts()
    eyes = frame_eyes(later)
    counts = kernels_between(before, kernel_counts())
    assert len(eyes.users) and counts["launches"] >= 1 and counts["compiled"] == 0, counts

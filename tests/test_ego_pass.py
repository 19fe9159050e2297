"""One ego trace for every lamp (render/ego_pass.py): each lamp's light is Mitsuba's own path
render of that lamp alone, the traces a frame needs, and the renderer using them."""
import numpy as np
import pytest

from ledsim_testing import SCENES
from ledsim.headlight import parse_illumination
from ledsim.render import RigLamps, SceneRenderer
from ledsim.render.ego_pass import lit_lamps, plan
from ledsim.photometry.projector import PROJECTOR_SCALE
from ledsim.render.renderer import EMITTER_PREFIX, RenderSettings, ego_seed
from ledsim.rig import HD_MODULE, Rig
from ledsim.spectra import luminance


@pytest.fixture(scope="module")
def rig():
    return Rig.load(None).with_camera(width=64, height=36)


@pytest.fixture(scope="module")
def street(rig):
    return SceneRenderer(SCENES / "demo_street.xml", rig, RenderSettings(spp=4, ego_spp=16, seed=5, ambient_lux=0.3),
                         lamps=RigLamps(rig))


def _ills(*specs):
    return [parse_illumination(s) for s in specs]


def test_plan_shares_a_trace_per_hd_texture(rig):
    traces = plan(rig, _ills("hb", "checker0.5", "checker0.5+mask", "lb", "checker0.5+lb"))
    assert [[i.spec for i in t.illuminations] for t in traces] == [["hb", "lb", "checker0.5", "checker0.5+lb"],
                                                                   ["checker0.5+mask"]]
    beams = ("low_beam_left", "low_beam_right", "high_beam_left", "high_beam_right")
    assert traces[0].lamps == (HD_MODULE, *beams) and traces[1].lamps == (HD_MODULE,)
    assert [t.lamps for t in plan(rig, _ills("hb"))] == [("high_beam_left", "high_beam_right")]
    assert plan(rig, []) == []
    assert lit_lamps(rig, parse_illumination("checker0.5+hb")) == [HD_MODULE, "high_beam_left", "high_beam_right"]


def _path_render(r, lamp, spp, seed):
    """Mitsuba's ``path`` integrator with ``lamp`` the only light."""
    r.groups.ego_only({f"{EMITTER_PREFIX}{lamp}.": (PROJECTOR_SCALE, 1.0)})
    return r._mi_render(spp, seed)


def test_each_lamp_is_mitsubas_own_render_of_it_alone(street):
    """Same seed and spp: every lamp's channel of one joint trace equals Mitsuba's path render with
    that lamp the only light, to float rounding (the trace draws path.cpp's sample dimensions and a
    delta light's estimate uses no random number), so each illumination's image is unbiased and
    the high beam's is the sum of its lamps' renders."""
    r, seed, spp = street, 11, 16
    ills = _ills("checker0.5", "hb")
    joint = r.render_ego_joint(ills, spp, seed)
    hd = _path_render(r, HD_MODULE, spp, seed)   # the pattern's texture stays loaded
    assert np.allclose(joint["checker0.5"], hd, rtol=1e-5, atol=1e-6) and luminance(hd).mean() > 0
    high = sum(_path_render(r, n, spp, seed) for n in ("high_beam_left", "high_beam_right"))
    assert np.allclose(joint["hb"], high, rtol=1e-5, atol=1e-6)


def test_renderer_uses_one_trace_per_frame(street, monkeypatch):
    """SceneRenderer.record plans one trace for the pair; each image is scene lights + its lamps' light,
    and the same seed gives the same bytes."""
    import ledsim.render.ego_pass as ego_pass

    traced = []
    real = ego_pass.trace_lamps

    def counting(scene, sensor, lamps, max_depth, spp, seed):
        traced.append((len(lamps), spp))
        return real(scene, sensor, lamps, max_depth, spp, seed)

    monkeypatch.setattr(ego_pass, "trace_lamps", counting)
    ills = _ills("checker0.5", "hb")
    rec = street.record(ills)
    # HD module + two high beams, once, at the count the high beam's own render would have (two
    # lamps x ego_spp 16 = 32 -> 64, ldsampler's next power of four)
    assert traced == [(3, 64)]
    scene = street.scene_lights_image()
    joint = street.render_ego_joint(ills)                    # default spp and seed: the record's
    for ill in ills:
        assert np.array_equal(rec.images[ill.spec], scene + joint[ill.spec])
    assert ego_seed(5) == ego_seed(street.settings.seed)


def test_one_trace_needs_one_hd_texture(street):
    from ledsim.errors import LedsimError

    with pytest.raises(LedsimError, match="one HD texture"):
        street.render_ego_joint(_ills("checker0.5", "checker1.0"))


def test_masked_and_plain_checker_see_the_same_paths(street, monkeypatch):
    """A checker and its masked version need two traces (one HD texture each): both at the frame's
    one count and seed, so the two images differ by the mask alone (common random numbers)."""
    import ledsim.render.ego_pass as ego_pass

    traced = []
    real = ego_pass.trace_lamps
    monkeypatch.setattr(ego_pass, "trace_lamps", lambda scene, sensor, lamps, depth, spp, seed:
                        traced.append((len(lamps), spp, seed)) or real(scene, sensor, lamps, depth, spp, seed))
    ills = _ills("hb", "checker1.0", "checker1.0+mask")
    street.plan(ills)
    images = {i.spec: street.ego_image(i) for i in ills}
    assert traced == [(3, 64, ego_seed(5)), (1, 64, ego_seed(5))]
    # same paths: each sample's light is its path weight x the texture, and the mask only lowers the
    # texture, so no pixel gets brighter; the demo street's car is masked, so some get darker.
    # (Independent paths would scatter both ways.)
    plain, masked = images["checker1.0"], images["checker1.0+mask"]
    assert np.all(masked <= plain * (1 + 1e-5) + 1e-7)
    assert luminance(masked).sum() < 0.99 * luminance(plain).sum()

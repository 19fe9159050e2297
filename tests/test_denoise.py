"""Denoising the scene's own lights (render/denoise.py): less error, no lost light, the pattern raw."""
import numpy as np
import pytest

from ledsim.errors import LedsimError
from ledsim.headlight import parse_illumination
from ledsim.render import RigLamps, SceneRenderer
from ledsim.render.renderer import RenderSettings
from ledsim.rig import Rig
from ledsim.spectra import luminance

pytest.importorskip("pyoidn")

# A street canyon in miniature: a road between two walls lit by twelve street lights (projectors
# pointing down), a lit window and the night sky. With 14 scene emitters next-event estimation
# picks the light that lights a wall point in one sample out of ~12: the salt noise of raw renders.
LIGHTS = "\n".join(
    f'''  <emitter type="projector" id="street.{i}"><float name="fov" value="100"/><float name="scale" value="30"/>
    <transform name="to_world"><lookat origin="{6 + 5 * (i // 2)}, {4 if i % 2 else -4}, 7"
      target="{6 + 5 * (i // 2)}, {4 if i % 2 else -4}, 0" up="1, 0, 0"/></transform></emitter>'''
    for i in range(12))
CANYON_XML = f"""<scene version="3.0.0">
  <shape type="rectangle" id="road.0"><transform name="to_world"><scale value="200"/></transform>
    <bsdf type="diffuse"><rgb name="reflectance" value="0.1"/></bsdf></shape>
  <shape type="rectangle" id="wall.0"><transform name="to_world"><scale x="40" y="1" z="10"/>
    <rotate x="1" angle="90"/><translate x="30" y="6" z="0"/></transform>
    <bsdf type="diffuse"><rgb name="reflectance" value="0.5"/></bsdf></shape>
  <shape type="rectangle" id="wall.1"><transform name="to_world"><scale x="40" y="1" z="10"/>
    <rotate x="1" angle="-90"/><translate x="30" y="-6" z="0"/></transform>
    <bsdf type="diffuse"><rgb name="reflectance" value="0.5"/></bsdf></shape>
  <shape type="rectangle" id="window.0"><transform name="to_world"><scale x="1.5" y="1" z="1"/>
    <rotate x="1" angle="90"/><translate x="20" y="5.95" z="3"/></transform>
    <bsdf type="diffuse"><rgb name="reflectance" value="0.0"/></bsdf>
    <emitter type="area"><rgb name="radiance" value="20, 14, 7"/></emitter></shape>
{LIGHTS}
</scene>
"""


@pytest.fixture(scope="module")
def canyon(tmp_path_factory):
    rig = Rig.load(None).with_camera(width=96, height=54)
    xml = tmp_path_factory.mktemp("canyon") / "canyon.xml"
    xml.write_text(CANYON_XML)
    lamps = RigLamps(rig)

    def renderer(denoise, spp=16, seed=3):
        return SceneRenderer(xml, rig, RenderSettings(spp=spp, seed=seed, ambient_lux=0.2, denoise=denoise),
                             lamps=lamps)
    return renderer


def test_denoised_scene_lights_closer_to_the_reference_and_keep_their_light(canyon):
    """16 spp against a 1024-spp raw reference: relative L1 at most 0.6x the raw render's
    (measured ~0.4x), mean luminance within 2 % of the reference's (the energy correction;
    OIDN alone loses a few % on such frames)."""
    ref = luminance(canyon("none", spp=1024, seed=11).scene_lights_image())
    raw = luminance(canyon("none").scene_lights_image())
    den = luminance(canyon("scene-lights").scene_lights_image())
    l1 = lambda y: float(np.abs(y - ref).mean() / ref.mean())   # noqa: E731
    assert l1(raw) > 0.1, l1(raw)            # the scene is noisy enough to tell
    assert l1(den) < 0.6 * l1(raw), (l1(den), l1(raw))
    assert abs(den.mean() / ref.mean() - 1) < 0.02, den.mean() / ref.mean()


def test_emitters_and_the_ego_lamps_stay_raw(canyon):
    raw_r, den_r = canyon("none"), canyon("scene-lights")
    raw, den = raw_r.scene_lights_image(), den_r.scene_lights_image()
    emitter = den_r.ground_truth().emitter
    sky = ~np.isfinite(den_r.ground_truth().depth_z)
    assert emitter[sky].all() and emitter.sum() > sky.sum()    # the window too
    assert np.array_equal(den[emitter], raw[emitter])
    assert not np.array_equal(den[~emitter], raw[~emitter])
    for spec in ("checker1.0", "hb"):   # the image = denoised scene lights + the raw ego lamps
        ill = parse_illumination(spec)
        assert np.array_equal(den_r.render(ill), den + den_r.ego_image(ill))
        assert np.array_equal(den_r.ego_image(ill), raw_r.ego_image(ill))


def test_config_and_cli_checks(tmp_path):
    from ledsim.dataset.config import parse_config

    base = {"maps": [{"name": "w", "split": "train", "scene": "wall.xml"}]}
    (tmp_path / "wall.xml").write_text('<scene version="3.0.0"/>')
    plain = parse_config(dict(base), tmp_path)
    assert plain.denoise == "none" and "denoise" not in plain.to_json()   # older datasets still resume
    cfg = parse_config({**base, "denoise": "scene-lights"}, tmp_path)
    assert cfg.to_json()["denoise"] == "scene-lights" and cfg.fingerprint() != plain.fingerprint()
    with pytest.raises(LedsimError, match="denoise must be one of"):
        parse_config({**base, "denoise": "oidn"}, tmp_path)
    with pytest.raises(LedsimError, match="needs light groups.*light_groups = true"):
        parse_config({**base, "denoise": "scene-lights", "light_groups": False}, tmp_path)


def test_cli_denoise_recorded(tmp_path):
    import json

    from ledsim.cli import main
    from ledsim_testing import SCENES

    out = tmp_path / "r"
    assert main(["render", str(SCENES / "demo_street.xml"), "-p", "hb", "--width", "48", "--height", "27",
                 "--spp", "4", "--denoise", "scene-lights", "--no-preview", "-q", "--out", str(out)]) == 0
    assert json.loads((out / "camera_params.json").read_text())["denoise"] == "scene-lights"
    assert main(["render", str(SCENES / "demo_street.xml"), "--denoise", "scene-lights", "--no-light-groups",
                 "-q", "--out", str(tmp_path / "r2")]) == 2

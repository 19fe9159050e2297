"""The scene-lights folder (illumination spec ``scene-lights``) and led_depth's input spec that
recomposes inputs from it (led_depth/inputs.py).

Two tiny 2-frame datasets (64x36, 2 spp, the wall scene under a 0.5 lx sky): the clean nsdd rig
and the prototype rig (lens glare + sensor noise, the hard case for bit-identity).
"""
from __future__ import annotations

import dataclasses
import json
import math
from pathlib import Path

import numpy as np
import pytest

from ledsim.errors import LedsimError

REPO = Path(__file__).resolve().parents[1]

CONFIG = f"""
name = "composed"
seed = 5
frames_per_map = 2
width = 64
height = 36
spp = 2
ambient_lux = 0.5
rig = "{{rig}}"

[illuminations]
HB = "hb"
Pattern = "checker0.5"
Scene = "scene-lights"

[[maps]]
name = "wall"
split = "train"
scene = "{REPO / 'scenes' / 'wall.xml'}"
[maps.vary]
distance = [5.0, 30.0]
"""
FOLDERS = ("HB", "Pattern", "Scene")


def config_file(tmp: Path, rig: str, text: str = CONFIG) -> Path:
    p = tmp / f"{rig}.toml"
    p.write_text(text.replace("{rig}", rig))
    return p


@pytest.fixture(scope="module", params=["nsdd", "prototype"])
def dataset(request, tmp_path_factory):
    from ledsim.dataset import generate, load_config

    tmp = tmp_path_factory.mktemp(f"scene_{request.param}")
    cfg = load_config(config_file(tmp, request.param))
    s = generate(cfg, tmp / "ds", workers=1, progress=False, log=lambda m: None)
    assert s.complete and s.made == 2, s.text()
    return cfg, tmp / "ds"


def hdr(root: Path, folder: str, k: int) -> np.ndarray:
    from led_depth.inputs import read_hdr

    return read_hdr(root / folder / "train" / "wall" / "hdr_color" / f"{k}.exr")


def ego_only(cfg, k: int) -> dict[str, np.ndarray]:
    """The frame's ego-lamp images rendered again on their own (same settings, seed and plan)."""
    from ledsim.dataset import FrameWorker, plan
    from ledsim.dataset.frame_scene import frame_scene
    from ledsim.headlight import parse_illumination
    from ledsim.render.renderer import RenderSettings

    job = plan(cfg)[k]
    w = FrameWorker(cfg, "/nonexistent", overlap_io=False)
    scene = frame_scene(cfg.maps[0], job.index, job.seed, dataset_seed=cfg.seed)
    settings = RenderSettings(spp=cfg.spp, seed=job.seed, max_depth=cfg.max_depth, ambient_lux=cfg.ambient_lux,
                              variant=w.variant, sampler=cfg.sampler, ego_spp=cfg.ego_spp)
    r = w.make_renderer(scene, settings)
    ills = [parse_illumination(s) for s in cfg.illuminations.values()]
    r.plan(ills)
    return {ill.spec: r.ego_image(ill) for ill in ills if r.lit_lamps(ill)}


# -- the dataset folder --------------------------------------------------------------------------
def test_pattern_minus_scene_is_the_ego_image_and_hb_minus_scene_is_light(dataset):
    cfg, root = dataset
    if cfg.rig != "nsdd":
        pytest.skip("one rig is enough: the HDR images do not depend on the camera model")
    ego = ego_only(cfg, 0)
    s, p, h = hdr(root, "Scene", 0), hdr(root, "Pattern", 0), hdr(root, "HB", 0)
    assert s.mean() > 0.01 and ego["checker0.5"].mean() > 0.01   # both terms are there
    # X was stored as fl(S + E): X - S recovers E to the rounding of X
    rounding = 2 * np.spacing(np.maximum(np.abs(p), np.abs(s)))
    assert np.all(np.abs((p - s) - ego["checker0.5"]) <= rounding)
    assert np.all(h - s >= -2 * np.spacing(np.abs(h)))
    assert np.all(np.abs((h - s) - ego["hb"]) <= 2 * np.spacing(np.maximum(np.abs(h), np.abs(s))))


def test_scene_folder_verifies_and_its_glare_is_none(dataset):
    from ledsim.dataset import verify

    _cfg, root = dataset
    assert verify(root) == ([], 2)
    glare = json.loads((root / "Scene/train/wall/glare/0.json").read_text())
    assert glare["lamps_on"] == [] and glare["summary"]["max_intensity_cd"] == 0.0


def test_the_option_adds_only_its_folder_to_the_fingerprint(tmp_path):
    from ledsim.dataset import load_config

    with_scene = load_config(config_file(tmp_path, "nsdd")).to_json()
    without = load_config(config_file(tmp_path, "nsdd", CONFIG.replace('Scene = "scene-lights"\n', ""))).to_json()
    assert "scene-lights" not in json.dumps(without)
    assert with_scene.pop("illuminations") == {**without.pop("illuminations"), "Scene": "scene-lights"}
    assert with_scene == without


@pytest.mark.parametrize("edit, message", [
    (("spp = 2", "spp = 2\nlight_groups = false"), "needs light_groups = true"),
    (('"scene-lights"', '"scene-lights+hb"'), "stands alone"),
])
def test_bad_scene_lights_configs_are_one_line(tmp_path, edit, message):
    from ledsim.dataset import load_config

    with pytest.raises(LedsimError) as exc:
        load_config(config_file(tmp_path, "nsdd", CONFIG.replace(*edit)))
    assert message in str(exc.value) and "\n" not in str(exc.value)


# -- led_depth's input spec ------------------------------------------------------------------------
def loader_images(root: Path, folder: str, spec: dict, *, cache: bool = False):
    pytest.importorskip("torch")
    from led_depth.data import index_frames
    from led_depth.inputs import input_loader

    loader = input_loader(spec, cache=cache)
    return [(f, loader.image(f)) for f in index_frames(root, folder, "train")], loader


def test_default_spec_is_ldr_color_bit_for_bit(dataset):
    """Lens glare and sensor noise included (prototype rig): the writer's camera and seed."""
    from ledsim.io import read_png

    _cfg, root = dataset
    for folder in FOLDERS:
        for f, img in loader_images(root, folder, {})[0]:
            ldr = read_png(f.image)
            assert img.dtype == np.uint8 and np.array_equal(img, ldr), (folder, f.stem)


def test_scene_weight_alone_gives_the_scene_folder(dataset):
    """k_ego = 0 on the pattern frames is S itself: the Scene folder's own ldr_color (clean rig:
    no noise seed involved)."""
    from ledsim.io import read_png

    cfg, root = dataset
    if cfg.rig != "nsdd":
        pytest.skip("with sensor noise the folders' seeds differ by design")
    for f, img in loader_images(root, "Pattern", {"k_ego": 0.0})[0]:
        assert np.array_equal(img, read_png(root / "Scene/train/wall/ldr_color" / f"{f.stem}.png"))


def test_ego_weight_scales_the_ego_light_only(dataset):
    """k_scene = 1, k_ego = 2 adds the ego lamps' light once more: the image of S + 2 (X - S)."""
    from ledsim.render.outputs import encode_ldr

    cfg, root = dataset
    if cfg.rig != "nsdd":
        pytest.skip("clean rig: the camera is encode_ldr alone")
    white = json.loads((root / "HB/train/wall/camera_params/0.json").read_text())["exposure_white_cd_m2"]
    images, _ = loader_images(root, "HB", {"k_ego": 2.0})
    for f, img in images:
        s, h = hdr(root, "Scene", int(f.stem)), hdr(root, "HB", int(f.stem))
        want = encode_ldr(s + 2 * (h - s), white)
        assert np.abs(img.astype(int) - want.astype(int)).max() <= 1   # 2X - S vs S + 2(X - S): rounding
        assert img.astype(int).sum() > encode_ldr(h, white).astype(int).sum()


def test_log_camera_hand_values():
    from led_depth.inputs import log_luminance

    hdr = np.array([[[1e-4] * 3, [1e-3] * 3, [1.0] * 3, [1e3] * 3, [1e5] * 3, [np.nan] * 3]], np.float32)
    assert np.allclose(log_luminance(hdr), [[0.0, 0.0, 0.5, 1.0, 1.0, 0.0]], atol=1e-6)


def test_component_cache_decodes_once(dataset, monkeypatch):
    import led_depth.inputs as inputs

    _cfg, root = dataset
    calls = []
    real = inputs.read_hdr
    monkeypatch.setattr(inputs, "read_hdr", lambda p: calls.append(p) or real(p))
    first, loader = loader_images(root, "HB", {"k_scene": 0.5}, cache=True)
    again = [loader.image(f) for f, _img in first]
    assert len(calls) == 4 and all(np.array_equal(a, img) for a, (_f, img) in zip(again, first))


@pytest.mark.parametrize("spec, message", [
    ({"camera": "film"}, "input.camera must be one of"),
    ({"k_ego": -1.0}, "input.k_ego must be a finite number >= 0"),
    ({"k_scene": math.nan}, "input.k_scene must be a finite number >= 0"),
    ({"k_scene": True}, "input.k_scene must be a finite number >= 0"),
    ({"gain": 2.0}, "input must be a table of"),
    ("rig", "input must be a table of"),
])
def test_bad_input_specs_are_one_line(spec, message):
    pytest.importorskip("torch")
    from led_depth.errors import LedDepthError
    from led_depth.train import TrainConfig

    with pytest.raises(LedDepthError) as exc:
        dataclasses.replace(TrainConfig(), input=spec).check()
    assert message in str(exc.value) and "\n" not in str(exc.value)


def test_scene_weight_without_a_scene_folder_is_one_line(tmp_path):
    pytest.importorskip("torch")
    from led_depth.data import write_synthetic
    from led_depth.errors import LedDepthError

    root = write_synthetic(tmp_path / "syn", splits=("train",), frames=1, size=(16, 24))
    with pytest.raises(LedDepthError) as exc:
        loader_images(root, "HB", {"k_ego": 0.5})
    assert "camera_params" in str(exc.value) and "\n" not in str(exc.value)


def test_scene_weight_on_a_dataset_without_scene_lights_is_one_line(dataset, tmp_path):
    import shutil

    from led_depth.errors import LedDepthError

    cfg, root = dataset
    if cfg.rig != "nsdd":
        pytest.skip("one rig is enough")
    old = tmp_path / "old"
    shutil.copytree(root / "HB", old / "HB")   # copies, not links: the edit stays here
    for p in (old / "HB/train/wall/camera_params").glob("*.json"):
        cam = json.loads(p.read_text())
        del cam["frame"]["illuminations"]["Scene"]
        p.write_text(json.dumps(cam))
    with pytest.raises(LedDepthError) as exc:
        loader_images(old, "HB", {"k_scene": 0.0})
    assert "no 'scene-lights' illumination" in str(exc.value) and "\n" not in str(exc.value)


def test_training_and_evaluation_use_the_spec(dataset, tmp_path, monkeypatch):
    """The spec reaches the trainer's datasets and, from the checkpoint, the evaluation."""
    pytest.importorskip("torch")
    import led_depth.inputs as inputs
    from led_depth.evaluate import EvalOptions, evaluate_checkpoint
    from led_depth.train import TrainConfig, train

    cfg, root = dataset
    if cfg.rig != "nsdd":
        pytest.skip("one rig is enough")
    made = []
    real = inputs.InputLoader.image
    monkeypatch.setattr(inputs.InputLoader, "image", lambda self, f: made.append(self.spec) or real(self, f))
    run = TrainConfig.from_preset("tiny", root=str(root), out=str(tmp_path / "run"), train_illumination="HB",
                                  val_split="train", epochs=1, progress=False, input={"k_ego": 0.5, "camera": "log"})
    train(run)
    assert made and all(s == inputs.InputSpec(k_ego=0.5, camera="log") for s in made)
    made.clear()
    evaluate_checkpoint(tmp_path / "run" / "best.pt", root, "Pattern", "train", opts=EvalOptions(progress=False, workers=0))
    assert len(made) == 2 and made[0].camera == "log"

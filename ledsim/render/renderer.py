"""Render one scene under several illuminations, plus its ground truth, in physical units.

    r = SceneRenderer("scenes/demo_street.xml", Rig.load(), RenderSettings(spp=32))
    gt = r.ground_truth()
    img = r.render(parse_illumination("checker0.5"))   # (H, W, 3) float32, cd/m^2
    rec = r.record([parse_illumination("hb")])          # all of it as plain data (render/record.py)

The scene is loaded once; each illumination only swaps lamp textures / scales through
``mi.traverse`` (no reload, no kernel recompilation). With light groups (the default) the scene's
own lights are rendered once per frame and each illumination adds its ego lamps alone
(render/groups.py), all illuminations' lamps from one trace (render/ego_pass.py, JIT variants);
``light_groups=False`` renders every light in one pass.

Seeds: the scene-lights image uses ``seed``, every ego image ``ego_seed(seed)`` (the top bit
flipped, so it never equals a dataset frame's 31-bit scene seed). Each image is an unbiased
estimate whatever the seeds, so their sum is too; distinct seeds keep the two noises independent
(with one seed both passes would trace the same camera rays and their errors would add
coherently, and the composed image's noise would not be what the composition test measures).
All illuminations of a frame share the ego seed: common random numbers, so the pattern and
high-beam images differ by their lamps and less by chance.
"""
from __future__ import annotations

import dataclasses
import time
from functools import cached_property
from pathlib import Path

import numpy as np

from ..errors import LedsimError
from ..headlight import HeadlightEmission, Illumination, module_preset, parse_illumination, pattern_matrix
from ..headlight.emission import LensSampler, envelope
from ..photometry import load_photometry
from ..photometry.projector import PROJECTOR_SCALE, ProjectorTexture, photometry_texture, projector_dict, texel_directions
from ..rig import HD_MODULE, Rig
from ..scenes.export import scene_digest
from ..spectra import lamp_rgb
from ..versions import package_versions
from . import ego_pass
from .denoise import denoise_scene_lights
from .groundtruth import GroundTruth, compute_ground_truth
from .groups import LightGroups
from .record import CameraRecord, LampRecord, RenderRecord, ShapeBoxes, image_camera
from .relight import Relighter
from .road_users import frame_glare, hd_texture
from .scene import build_scene, to_scalar_transform
from .settings import (EMITTER_PREFIX, RenderSettings, RenderStats,  # noqa: F401 (the renderer's API)
                       check_illumination, ego_seed, lit_lamps)
from .variant import choose_variant


def hd_texture_step(module) -> float:
    """Texel spacing that resolves both the pixel grid and the blur of the module."""
    return float(np.clip(min(module.pitch_h_deg, module.pitch_v_deg) / 4,
                         0.01, max(module.lens.blur_sigma0_deg / 2, 0.01)))


def hd_extent(module) -> tuple[float, float]:
    corner = float(np.hypot(module.fov_h_deg / 2, module.fov_v_deg / 2))
    margin = 4 * float(module.lens.sigma_deg(corner + 1)) + 0.5
    return module.fov_h_deg / 2 + margin, module.fov_v_deg / 2 + margin


class HDTextureGrid:
    """The HD module's projector texture grid, with everything that does not depend on the pattern
    (lens taps per texel, base photometry x vignetting x colour x cos^3) computed once."""

    def __init__(self, module, base, rgb):
        h, v, cos_theta, self.fov_x = texel_directions(*hd_extent(module), hd_texture_step(module))
        self.sampler = LensSampler(module, h, v)
        self.weight = envelope(module, base, rgb, h, v) * (cos_theta**3)[..., None].astype(np.float32)

    def texture(self, emission: HeadlightEmission | None) -> ProjectorTexture:
        if emission is None:
            return ProjectorTexture(np.zeros_like(self.weight), self.fov_x)
        texels = emission.modulation(None, None, self.sampler) * self.weight
        return ProjectorTexture(np.ascontiguousarray(texels, np.float32), self.fov_x)


class RigLamps:
    """What the rig's lamps emit, independent of any scene: photometry, beam textures, the HD
    module's texture grid and its texture per pattern (memoised). Build once, reuse for every scene
    (a dataset renders thousands of scenes with the same lamps)."""

    def __init__(self, rig: Rig, beam_step_deg: float = 0.1, module=None):
        hd = rig.hd_module
        self.rig = rig
        self.module = module or module_preset(hd.preset or "nsdd")
        self.photometry = {HD_MODULE: load_photometry(hd.photometry)}
        self.photometry.update({name: load_photometry(lamp.photometry) for name, lamp in rig.lamps.items()})
        self.hd_rgb = lamp_rgb(hd.spectrum)
        self.hd_grid = HDTextureGrid(self.module, self.photometry[HD_MODULE], self.hd_rgb)
        self.beam_textures: dict[str, ProjectorTexture] = {
            name: photometry_texture(self.photometry[name], lamp_rgb(lamp.spectrum), beam_step_deg)
            for name, lamp in rig.lamps.items()}
        self._hd_textures: dict[str | None, ProjectorTexture] = {}
        self._emissions: dict[str, HeadlightEmission] = {}

    def emission(self, pattern: str) -> HeadlightEmission:
        """The unmasked pattern's emission (memoised: the glare report of every frame asks for it)."""
        if pattern not in self._emissions:
            self._emissions[pattern] = HeadlightEmission(self.module, pattern_matrix(pattern, self.module),
                                                         self.photometry[HD_MODULE], self.hd_rgb)
        return self._emissions[pattern]

    def hd_texture(self, pattern: str | None) -> ProjectorTexture:
        if pattern not in self._hd_textures:
            self._hd_textures[pattern] = self.hd_grid.texture(None if pattern is None else self.emission(pattern))
        return self._hd_textures[pattern]


class SceneRenderer:
    def __init__(self, scene_path, rig: Rig, settings: RenderSettings = RenderSettings(), *, module=None,
                 camera_to_world: np.ndarray | None = None, scene_params: dict | None = None,
                 lamps: RigLamps | None = None):
        """``lamps``: a RigLamps of the same rig to reuse across scenes (built here if None)."""
        t0 = time.perf_counter()
        self.variant, self.variant_reason = choose_variant(settings.variant)
        import mitsuba as mi   # heavy and variant-bound: loaded only where a render runs

        self.settings, self.rig = settings, rig
        self.window = settings.window
        cam = rig.camera
        if self.window is not None and (self.window.frame_width, self.window.frame_height) != (cam.width, cam.height):
            raise LedsimError(f"the window is of a {self.window.frame_width}x{self.window.frame_height} frame but "
                              f"the camera is {cam.width}x{cam.height}")
        self.stats = RenderStats()
        self.lamps = lamps or RigLamps(rig, settings.beam_step_deg, module)
        self.module, self.photometry = self.lamps.module, self.lamps.photometry
        # Lamp poses depend on the camera pose, which may come from the scene's sensor: the lamps
        # are created at the origin and moved once the scene is loaded (to_world is traversable).
        identity = to_scalar_transform(np.eye(4))
        lamp_dicts = {EMITTER_PREFIX + HD_MODULE: projector_dict(self.lamps.hd_texture(None), identity)}
        for name, tex in self.lamps.beam_textures.items():
            lamp_dicts[EMITTER_PREFIX + name] = projector_dict(tex, identity)
        self.loaded = build_scene(scene_path, rig, lamp_dicts, settings, camera_to_world=camera_to_world,
                                  params=scene_params,
                                  pad=settings.share_kernels and not self.variant.startswith("scalar"))
        self.params = mi.traverse(self.loaded.scene)
        self.groups = LightGroups(self.params, [f"{k}." for k in lamp_dicts])
        self._scene_image = None
        self._ground_truth = None
        self._traces: list = []          # render/ego_pass.py's plan of the ego traces (see plan())
        self._trace_spp: int | None = None
        self._ego_images: dict[str, np.ndarray] = {}
        self.lamp_to_world = {HD_MODULE: rig.lamp_to_world(rig.hd_module, self.loaded.camera_to_world)}
        self.lamp_to_world.update({n: rig.lamp_to_world(l, self.loaded.camera_to_world) for n, l in rig.lamps.items()})
        for name, m in self.lamp_to_world.items():
            self.params[f"{EMITTER_PREFIX}{name}.to_world"] = to_scalar_transform(m)
        self.params.update()
        self.stats.load_s = time.perf_counter() - t0

    # -- lamps ---------------------------------------------------------------------------
    def _lamps_on(self, illumination: Illumination) -> dict[str, bool]:
        """Which ego lamps the illumination lights; loads the HD module's pattern texture."""
        import mitsuba as mi   # heavy and variant-bound: loaded only where a render runs

        check_illumination(self.rig, illumination)
        lit = set(lit_lamps(self.rig, illumination))
        on = {name: name in lit for name in (HD_MODULE, *self.rig.lamps)}
        if illumination.pattern is not None:   # a masked pattern is built per frame from its road users
            tex = hd_texture(self, illumination)
            self.params[f"{EMITTER_PREFIX}{HD_MODULE}.irradiance.data"] = mi.TensorXf(tex.texels)
        return on

    def illuminate(self, illumination: Illumination) -> None:
        """Switch lamps for a one-pass render: the scene's lights on, the illumination's lamps on."""
        t0 = time.perf_counter()
        on = self._lamps_on(illumination)
        self.groups.scene_only()
        any_on = any(on.values()) or self.groups.has_scene_lights
        for name, state in on.items():
            key = f"{EMITTER_PREFIX}{name}"
            self.params[f"{key}.scale"] = PROJECTOR_SCALE if state else 0.0
            # Off lamps get no light samples at all (uniform emitter sampling would waste them).
            self.params[f"{key}.sampling_weight"] = 1.0 if (state or not any_on) else 0.0
        self.params.update()
        self.stats.setup_s[illumination.spec] = time.perf_counter() - t0

    def _mi_render(self, spp: int, seed: int) -> np.ndarray:
        import mitsuba as mi   # heavy and variant-bound: loaded only where a render runs

        img = mi.render(self.loaded.scene, sensor=self.loaded.sensor, spp=spp, seed=seed)
        return np.asarray(img, dtype=np.float32)[..., :3]

    def render_scene_lights(self, spp: int, seed: int) -> np.ndarray:
        """The frame under its own lights only (every ego lamp off), at ``spp`` and ``seed``."""
        self.groups.scene_only()
        if not self.groups.has_scene_lights:
            im = self.image_camera()
            return np.zeros((im.height, im.width, 3), np.float32)
        return self._mi_render(self.settings.samples(spp), seed)

    def scene_lights_image(self) -> np.ndarray:
        """:meth:`render_scene_lights` at the settings' spp and seed (denoised if the settings say
        so), rendered once per frame and kept."""
        if self._scene_image is None:
            t0 = time.perf_counter()
            self._scene_image = self.render_scene_lights(self.settings.spp, self.settings.seed)
            if self.settings.denoise == "scene-lights" and self.groups.has_scene_lights:
                self._scene_image = denoise_scene_lights(self._scene_image, self.ground_truth().emitter)
            self.stats.scene_lights_s = time.perf_counter() - t0
        return self._scene_image

    def lit_lamps(self, illumination: Illumination) -> int:
        """How many ego lamps the illumination lights (the HD module counts as one)."""
        return len(lit_lamps(self.rig, illumination))

    def switch_ego(self, illumination: Illumination) -> int:
        """Scene lights off, the illumination's ego lamps on (each weighs 1 in light sampling);
        returns how many lamps are lit."""
        t0 = time.perf_counter()
        on = self._lamps_on(illumination)
        self.groups.ego_only({f"{EMITTER_PREFIX}{n}.": (PROJECTOR_SCALE, 1.0) for n, state in on.items() if state})
        self.stats.setup_s[illumination.spec] = time.perf_counter() - t0
        return sum(on.values())

    def render_ego(self, illumination: Illumination, spp: int | None = None, seed: int | None = None) -> np.ndarray:
        """The illumination's ego lamps alone (e.g. the HD module's pattern by itself), cd/m^2,
        at ``spp`` (default: :meth:`RenderSettings.lamp_spp`) and ``seed`` (default: the ego seed)."""
        lit = self.switch_ego(illumination)
        return self._mi_render(self.settings.samples(spp) if spp else self.settings.lamp_spp(lit),
                               ego_seed(self.settings.seed) if seed is None else seed)

    def plan(self, illuminations, frame=None) -> None:
        """Render these illuminations' ego images together, from as few traces as their HD textures
        allow (render/ego_pass.py), when the first of them is asked for. Without a plan each
        illumination gets a trace of its own. ``frame``: all of the frame's illuminations, when only
        some are traced (relighting composes the patterns): they set the count."""
        illuminations = list(illuminations)
        self._traces, self._ego_images = ego_pass.plan(self.rig, illuminations), {}
        self._trace_spp = self.frame_ego_spp(frame or illuminations)

    def frame_ego_spp(self, illuminations) -> int:
        """The count of every ego trace of a frame with these illuminations: what the one with the
        most lamps would get alone (``lamp_spp``). One count (and the ego seed) for all traces: a
        checker and its masked version in two traces see the same camera paths and differ by the
        mask alone."""
        return self.settings.lamp_spp(max([self.lit_lamps(ill) for ill in illuminations] + [1]))

    @property
    def joint_ego(self) -> bool:
        return ego_pass.traces_jointly(self.settings, self.variant)

    def ego_image(self, illumination: Illumination) -> np.ndarray:
        """The illumination's ego lamps alone, cd/m^2: from the planned joint trace (each lit lamp
        evaluated at every vertex, ``ego_spp`` samples), or :meth:`render_ego` without joint traces."""
        if not self.joint_ego:
            return self.render_ego(illumination)
        if illumination.spec not in self._ego_images:
            trace = next((t for t in self._traces if illumination.spec in {i.spec for i in t.illuminations}), None)
            self._ego_images.update(self._render_trace(trace, self._trace_spp) if trace else
                                    self.render_ego_joint([illumination]))
        return self._ego_images.pop(illumination.spec)

    def render_ego_joint(self, illuminations, spp: int | None = None, seed: int | None = None) -> dict[str, np.ndarray]:
        """Spec -> ego-lamp image of illuminations that share one HD texture (render/ego_pass.py),
        from one trace at ``spp`` and ``seed`` (default: the ego seed). Default spp: what the
        illumination with the most lamps would get alone (``lamp_spp``: the high beam's 2 x
        ``ego_spp``), so no image has fewer camera paths than its own render would, and the pattern
        gets more; every lamp is evaluated at every vertex. Needs a JIT variant."""
        for ill in illuminations:
            check_illumination(self.rig, ill)
        traces = ego_pass.plan(self.rig, illuminations)
        if len(traces) != 1 or len(traces[0].illuminations) != len(illuminations):
            raise LedsimError("one joint ego trace needs illuminations with one HD texture and a lamp each: "
                              + ", ".join(i.spec for i in illuminations))
        return self._render_trace(traces[0], spp, seed)

    def _render_trace(self, trace, spp: int | None = None, seed: int | None = None) -> dict[str, np.ndarray]:
        """:meth:`render_ego_joint` of one planned :class:`~ledsim.render.ego_pass.Trace`."""
        t0 = time.perf_counter()
        patterned = next((i for i in trace.illuminations if i.pattern is not None), None)
        if patterned is not None:
            self._lamps_on(patterned)   # loads the pattern's texture
        self.groups.ego_only({f"{EMITTER_PREFIX}{n}.": (PROJECTOR_SCALE, 1.0) for n in trace.lamps})
        for k, ill in enumerate(trace.illuminations):   # the switch is the first one's, once
            self.stats.setup_s[ill.spec] = time.perf_counter() - t0 if k == 0 else 0.0
        emitters = [self.params.properties[f"{EMITTER_PREFIX}{n}.scale"][2] for n in trace.lamps]
        spp = self.settings.samples(spp, at_least=True) if spp else self.frame_ego_spp(trace.illuminations)
        images = dict(zip(trace.lamps, ego_pass.trace_lamps(self.loaded.scene, self.loaded.sensor, emitters,
                                                            self.settings.max_depth, spp,
                                                            ego_seed(self.settings.seed) if seed is None else seed)))
        return {ill.spec: sum(images[n] for n in lit_lamps(self.rig, ill)) for ill in trace.illuminations}

    def render_one_pass(self, illumination: Illumination, spp: int | None = None, seed: int | None = None) -> np.ndarray:
        """Every light (scene's and the illumination's lamps) in one pass."""
        self.illuminate(illumination)
        return self._mi_render(self.settings.samples(spp) if spp else self.settings.scene_spp,
                               self.settings.seed if seed is None else seed)

    def render(self, illumination: Illumination) -> np.ndarray:
        """Linear RGB in cd/m^2, (H, W, 3) float32: scene lights + the illumination's lamps."""
        t0 = time.perf_counter()
        if not self.settings.light_groups:
            out = self.render_one_pass(illumination)
        elif self.lit_lamps(illumination):
            out = self.scene_lights_image() + self.ego_image(illumination)
        else:   # every ego lamp off: the scene's own lights are the whole image
            out = self.scene_lights_image().copy()
        self.stats.render_s[illumination.spec] = time.perf_counter() - t0
        return out

    def image_camera(self) -> CameraRecord:
        """The camera of the images this renderer makes (the window's when it has one)."""
        return image_camera(self.rig, self.window, self.loaded.camera_to_world)

    @cached_property
    def shape_boxes(self) -> ShapeBoxes:
        """World boxes of the scene's labelled shapes, one row per shape in the scene's order (the
        scene does not move: computed once)."""
        loaded = self.loaded
        keys, classes, lo, hi = [], [], [], []
        for shape in loaded.scene.shapes():
            lab = loaded.labels.get(loaded.key_to_id.get(shape.id(), shape.id()))
            if lab is None or not lab.instance:
                continue
            bb = shape.bbox()
            keys.append(lab.instance)
            classes.append(lab.semantic)
            lo.append([bb.min.x, bb.min.y, bb.min.z])
            hi.append([bb.max.x, bb.max.y, bb.max.z])
        return ShapeBoxes(tuple(keys), tuple(classes), np.array(lo, float).reshape(-1, 3),
                          np.array(hi, float).reshape(-1, 3))

    def ground_truth(self) -> GroundTruth:
        """The frame's ground truth (computed once; the denoiser's normals are its normals)."""
        if self._ground_truth is None:
            t0 = time.perf_counter()
            im = self.image_camera()   # the sensor's rays span its crop window: one per window pixel centre
            self._ground_truth = compute_ground_truth(self.loaded, im.width, im.height,
                                                      self.lamp_to_world[HD_MODULE], self.module)
            self.stats.ground_truth_s = time.perf_counter() - t0
        return self._ground_truth

    def record(self, illuminations, *, on_ground_truth=None, on_image=None) -> RenderRecord:
        """The ground truth, then each illumination's image and glare, as one
        :class:`~ledsim.render.record.RenderRecord`. ``illuminations``: Illumination objects or spec
        strings ("checker0.5", "hb").

        ``on_ground_truth(record)`` is called with the record before any image is rendered (no images
        yet) and ``on_image(illumination, record)`` after each image, with the record so far: a writer
        hands them to another thread and writes while the next image renders.
        """
        illuminations = [parse_illumination(i) if isinstance(i, str) else i for i in illuminations]
        specs = [ill.spec for ill in illuminations]
        if len(set(specs)) != len(specs):
            raise LedsimError(f"the same illumination is requested twice: {', '.join(specs)}")
        source = self._image_source(illuminations)
        rec = self._record_without_images(illuminations, source)
        if on_ground_truth is not None:
            on_ground_truth(rec)
        for ill in illuminations:
            image = source.render(ill)
            glare = frame_glare(self, ill)
            rec = dataclasses.replace(rec, images={**rec.images, ill.spec: image}, glare={**rec.glare, ill.spec: glare},
                                      stats=self.stats.snapshot())
            if on_image is not None:
                on_image(ill, rec)
        return rec

    def _image_source(self, illuminations):
        """What renders the frame's images (this renderer, or with ``relight`` a Relighter that
        composes every pattern from one trace of the module's light), the ego traces planned."""
        source = self
        if self.settings.relight:
            # at the frame's ego count: a relit pattern is then the true render of this frame
            source = Relighter(self, self.frame_ego_spp(illuminations) if self.joint_ego else None)
        # one ego trace for all of them (render/ego_pass.py); relit patterns are composed, not traced
        self.plan([ill for ill in illuminations if source is self or ill.pattern is None], illuminations)
        return source

    def _record_without_images(self, illuminations, source) -> RenderRecord:
        """The record of this frame before its images: camera, lamps, settings, ground truth."""
        lamps = {}
        for name, to_world in self.lamp_to_world.items():
            p = self.photometry[name]
            lamps[name] = LampRecord(to_world, Path(p.path).name, p.sha256, float(p.peak_cd))
        return RenderRecord(
            rig=self.rig, module=self.module, camera=self.image_camera(), lamps=lamps,
            scene_source=str(self.loaded.source), scene_sha256=scene_digest(self.loaded.spec),
            settings=self.settings, variant=self.variant, versions=package_versions(),
            ground_truth=self.ground_truth(), shapes=self.shape_boxes, images={}, glare={},
            stats=self.stats.snapshot(), spp=self.settings.scene_spp,
            ego_spp_per_lamp=self.settings.ego_spp_per_lamp if self.settings.light_groups else None,
            ego_seed=ego_seed(self.settings.seed), joint_ego=self.joint_ego,
            relight=source.describe(illuminations) if source is not self else None)

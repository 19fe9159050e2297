"""Render once, relight any pattern: capture the HD module's light of a frame once, compose it under
any pattern.

Why this is exact. The HD module is Mitsuba's ``projector``, a delta-position light: no ray ever
hits it, so in the ego-lamp image of a pattern (the module alone, render/groups.py) every
contribution of a path is a next-event-estimation sample at one of its vertices, and the projector
returns for it ``texture(uv) * pi * scale / (z^2 cos)`` (projector.cpp, 3.9.1), ``uv`` the
continuous texture coordinate of the direction from the lamp to the vertex. Everything but
``texture(uv)`` - the path's throughput, the BSDF, the geometry term, the shadow test, the sampled
directions - is independent of the pattern. So :class:`CaptureIntegrator` traces the path tracer's
paths once with the module's texture set to ones, and keeps per camera sample and per vertex that
pattern-independent RGB weight and ``uv``. The image under pattern P is then, per pixel,
``sum over its samples and vertices of weight * texture_P(uv) / spp`` (:meth:`HDCapture.compose`),
``texture_P`` looked up by a Mitsuba ``bitmap`` texture built like the projector's own (raw,
bilinear, clamped) from exactly the texels a true render would load (HDTextureGrid: blur, lateral
colour per channel, vignetting, floor), so the lens acts as in a true render, sub-texel.

:class:`CaptureIntegrator` is Mitsuba's ``path`` integrator unrolled (path.cpp, 3.9.1): the same
sampler dimensions in the same order (2D emitter sample, 1D + 2D BSDF sample, 1D Russian roulette
per vertex), the same masks, the film's box filter (one sample -> the pixel it was drawn in;
samples are pixel-major in the wavefront, integrator.cpp), so at the same seed and spp the relit
image equals the true render to float rounding and its noise is the true render's. It stops before
the last vertex's emission lookup: in an ego-lamp image nothing the camera or a bounce can hit
emits (scene lights are off, the projector cannot be hit), which also saves the path's last ray.

A frame's image under an illumination with a pattern is scene lights (rendered once, as today) +
the relit module (+ the illumination's other lamps, rendered as today's ego image); the high beam
and every illumination without a pattern stay true renders (:class:`Relighter`).

Needs a JIT variant (llvm / cuda: the whole image is one wavefront); in scalar_rgb the
:class:`Relighter` renders every image truly.
"""
from __future__ import annotations

import time
from dataclasses import dataclass, replace

import numpy as np

from ..errors import LedsimError
from ..photometry.projector import PROJECTOR_SCALE, texture_dict
from ..rig import HD_MODULE
from . import limits
from .path_steps import delta_light_path
from .road_users import hd_texture
from .settings import EMITTER_PREFIX, check_illumination, ego_seed, needs_light_groups

CAPTURE_BYTES = 20   # per camera sample and path vertex while capturing: RGB weight + uv, float32

_CLASSES: dict[str, type] = {}


def _next_event(scene, sampler, ctx, ray, si, throughput, active, active_next):
    """One vertex of path.cpp's loop up to its BSDF sample: the next-event estimate at the delta
    emitter (its weight and texture coordinate, zero where not sampled) and the BSDF sample that
    continues the path. The sampler's dimensions in path.cpp's order: 2D emitter, then 1D + 2D BSDF."""
    import drjit as dr   # with Mitsuba: loaded only where a render runs
    import mitsuba as mi   # heavy and variant-bound: loaded only where a render runs

    bsdf = si.bsdf(ray)
    active_em = active_next & mi.has_flag(bsdf.flags(), mi.BSDFFlags.Smooth)
    ds, em_weight = scene.sample_emitter_direction(si, sampler.next_2d(active), True, active_em)
    active_em &= ds.pdf != 0.0
    wo = si.to_local(ds.d)
    sample_1, sample_2 = sampler.next_1d(active), sampler.next_2d(active)
    bsdf_val, _pdf, bs, bsdf_weight = bsdf.eval_pdf_sample(ctx, si, wo, sample_1, sample_2, active)
    # a delta light: the MIS weight is 1
    weight = dr.select(active_em, throughput * (bsdf_val * em_weight), 0.0)
    return weight, dr.select(active_em, ds.uv, 0.0), bs, bsdf_weight


def _capture_class(mi):
    """The CaptureIntegrator class of the active variant (``mi.SamplingIntegrator`` is the variant's)."""
    import drjit as dr   # with Mitsuba: loaded only where a render runs

    class CaptureIntegrator(mi.SamplingIntegrator):
        """Mitsuba's path integrator for a scene whose only light is one delta emitter; keeps each
        sample's per-vertex emitter weight (the texture excluded: it is all ones while capturing)
        and the emitter's texture coordinate."""

        def __init__(self, props=mi.Properties()):
            super().__init__(props)
            self.max_depth = 1
            self.vertices: list[tuple] = []

        def aov_names(self):
            return []

        def sample(self, scene, sampler, ray, medium=None, active=True):
            vertices = []

            def vertex(ctx, ray, si, throughput, active, active_next):
                weight, uv, bs, bsdf_weight = _next_event(scene, sampler, ctx, ray, si, throughput, active,
                                                          active_next)
                vertices.append((weight, uv))
                return bs, bsdf_weight

            valid_ray = delta_light_path(scene, sampler, ray, active, self.max_depth, vertex)
            result = mi.Spectrum(0.0)
            for weight, _uv in vertices:   # in path order, as path.cpp adds them
                result += weight
            self.vertices = [(dr.select(valid_ray, w, 0.0), uv) for w, uv in vertices]
            for w, uv in self.vertices:
                dr.schedule(w, uv)   # evaluated in the render's own kernel
            return dr.select(valid_ray, result, 0.0), valid_ray, []

    return CaptureIntegrator


def capture_integrator(max_depth: int):
    """A :class:`CaptureIntegrator` of the active Mitsuba variant (the class is built once per variant)."""
    import mitsuba as mi   # heavy and variant-bound: loaded only where a render runs

    variant = mi.variant()
    if variant not in _CLASSES:
        _CLASSES[variant] = _capture_class(mi)
    integrator = _CLASSES[variant]()
    integrator.max_depth = int(max_depth)
    return integrator


def texture_object(texels: np.ndarray):
    """A Mitsuba bitmap texture configured as the projector's (photometry/projector.py ``texture_dict``)."""
    import mitsuba as mi   # heavy and variant-bound: loaded only where a render runs

    return mi.load_dict(texture_dict(texels))


def lookup_texture(texture):
    """The Mitsuba texture of a ProjectorTexture, built once and kept with it: RigLamps memoises a
    pattern's ProjectorTexture per process, so a dataset worker uploads each pattern's texels once
    (an upload costs as much as a composition: docs/render.md, Relighting). A bare array gets a
    new one."""
    if isinstance(texture, np.ndarray):
        return texture_object(texture), texture.shape[:2]
    cached = texture.__dict__.get("_relight_texture")
    if cached is None:
        cached = texture.__dict__["_relight_texture"] = texture_object(texture.texels)
    return cached, texture.texels.shape[:2]


def compact(weight, uv, spp: int) -> tuple:
    """Keep, of one vertex's samples, the pixels that any of their samples' module light reaches:
    (pixel ids, their samples' weights, uvs), pixel-major as in the wavefront. Only a few percent
    of a street frame's samples carry module light (sky, shadow, outside its narrow field: the
    shares on the demo street are in docs/render.md, Relighting). Whole
    pixels, not single samples, so a composition sums each pixel's samples in one block (same
    order every run, no atomic adds). None where the vertex holds no module light at all."""
    import drjit as dr   # with Mitsuba: loaded only where a render runs
    import mitsuba as mi   # heavy and variant-bound: loaded only where a render runs

    lit = (weight.x != 0.0) | (weight.y != 0.0) | (weight.z != 0.0)
    pixels = dr.compress(dr.block_sum(dr.select(lit, 1, 0), spp) > 0)
    if dr.width(pixels) == 0:   # e.g. no bounce reaches a lit surface
        return None
    j = dr.arange(mi.UInt32, dr.width(pixels) * spp)
    sample = dr.gather(mi.UInt32, pixels, j // spp) * spp + j % spp
    kept = pixels, dr.gather(mi.Color3f, weight, sample), dr.gather(mi.Point2f, uv, sample)
    dr.eval(kept)
    return kept


@dataclass
class HDCapture:
    """The HD module's light of one frame, per camera sample: weights (RGB, cd/m^2 per unit
    texel) and module-texture coordinates of each next-event vertex, for the pixels it reaches."""

    vertices: list          # per path vertex, compact()'s (pixel ids, weights, uvs) or None
    spp: int
    width: int
    height: int
    texture_shape: tuple    # (rows, cols) of the module's texture: uv only means something for it
    seed: int
    full: np.ndarray        # the captured image itself: the module under an all-ones texture

    def compose(self, texture, vertices: slice = slice(None)) -> np.ndarray:
        """The module's image under ``texture`` (a ProjectorTexture, or its (rows, cols, 3) texels:
        candela x cos^3), (H, W, 3) float32 cd/m^2. ``vertices``: which path vertices
        (slice(0, 1): direct light only)."""
        import drjit as dr   # with Mitsuba: loaded only where a render runs
        import mitsuba as mi   # heavy and variant-bound: loaded only where a render runs

        texture, shape = lookup_texture(texture)
        if tuple(shape) != tuple(self.texture_shape):
            raise LedsimError(f"relight: a {shape[0]}x{shape[1]} texture, but the frame was captured for "
                              f"{self.texture_shape[0]}x{self.texture_shape[1]}")
        image = dr.zeros(mi.Color3f, self.width * self.height)
        for kept in self.vertices[vertices]:
            if kept is None:
                continue
            pixels, weight, uv = kept
            si = dr.zeros(mi.SurfaceInteraction3f)
            si.uv = uv
            # the film's box filter: a pixel is the mean of its spp samples, which are consecutive
            sums = dr.block_sum(weight * texture.eval(si) * (1.0 / self.spp), self.spp)
            part = dr.zeros(mi.Color3f, self.width * self.height)
            dr.scatter(part, sums, pixels)   # one writer per pixel
            image += part
        return np.asarray(image, np.float32).T.reshape(self.height, self.width, 3)


def capture_hd(renderer, spp: int | None = None, seed: int | None = None) -> HDCapture:
    """Trace the HD module's light of the renderer's frame once (module alone, texture all ones), at
    ``spp`` (default: the ego image's of a pattern) and ``seed`` (default: the ego seed) - the
    samples :meth:`SceneRenderer.render_ego` of a pattern-only illumination would draw."""
    import mitsuba as mi   # heavy and variant-bound: loaded only where a render runs

    if not mi.variant() or mi.variant().startswith("scalar"):
        raise LedsimError("relighting needs a JIT variant (llvm_ad_rgb or cuda_ad_rgb), not "
                          f"{mi.variant() or 'none'}")
    s = renderer.settings
    spp = s.samples(spp) if spp else s.lamp_spp(1)
    seed = ego_seed(s.seed) if seed is None else int(seed)
    key = EMITTER_PREFIX + HD_MODULE
    emitter = renderer.params.properties[f"{key}.scale"][2]
    if not int(emitter.flags()) & int(mi.EmitterFlags.DeltaPosition):
        raise LedsimError("relight: the HD module is not a delta-position light")   # the premise above
    rows, cols = renderer.lamps.hd_grid.weight.shape[:2]
    renderer.groups.ego_only({f"{key}.": (PROJECTOR_SCALE, 1.0)})
    renderer.params[f"{key}.irradiance.data"] = mi.TensorXf(np.ones((rows, cols, 3), np.float32))
    renderer.params.update()
    integrator = capture_integrator(s.max_depth)
    img = mi.render(renderer.loaded.scene, sensor=renderer.loaded.sensor, integrator=integrator, spp=spp, seed=seed)
    full = np.asarray(img, np.float32)[..., :3]
    vertices = [compact(weight, uv, spp) for weight, uv in integrator.vertices]
    integrator.vertices = []
    h, w = full.shape[:2]
    return HDCapture(vertices, spp, w, h, (rows, cols), seed, full)


class Relighter:
    """A frame's images, with every HD-module pattern relit from one :class:`HDCapture`.

    ``render(illumination)`` has :meth:`SceneRenderer.render`'s contract (and fills its stats):
    scene lights + relit module (+ the illumination's other lamps, rendered truly); an illumination
    without a pattern (the high beam) is a true render, and so is every image in scalar_rgb. Light
    groups are required (the relit module is the ego-lamp image of the pattern)."""

    def __init__(self, renderer, spp: int | None = None):
        """``spp``: the module's samples (default: a pattern's own ego render's, ``lamp_spp(1)``;
        SceneRenderer.record passes the frame's joint ego-trace count, so a relit pattern is the true
        render of the same frame)."""
        import mitsuba as mi   # heavy and variant-bound: loaded only where a render runs

        if not renderer.settings.light_groups:
            raise needs_light_groups("relighting (the module's light composed on the scene lights)")
        s, win, cam = renderer.settings, renderer.window, renderer.rig.camera
        width, height = (win.width, win.height) if win is not None else (cam.width, cam.height)
        self.spp = spp or s.lamp_spp(1)
        need = float(width) * height * self.spp * max(s.max_depth - 1, 0) * CAPTURE_BYTES
        have = limits.available_memory()   # looked up on the module: tests set it
        if have is not None and need > have:
            raise LedsimError(f"relighting a {width}x{height} frame at {self.spp} spp captures "
                              f"{need / 1e9:.1f} GB and {have / 1e9:.1f} GB is available; use fewer --ego-spp "
                              f"or no --relight")
        self.renderer = renderer
        self.enabled = not mi.variant().startswith("scalar")
        self.capture: HDCapture | None = None
        self.capture_s = 0.0
        self.compose_s: dict[str, float] = {}

    def hd_image(self, illumination) -> np.ndarray:
        """The HD module alone under the illumination's pattern (masks included), relit."""
        if self.capture is None:
            t0 = time.perf_counter()
            self.capture = capture_hd(self.renderer, self.spp)
            self.capture_s = time.perf_counter() - t0
        t0 = time.perf_counter()
        img = self.capture.compose(hd_texture(self.renderer, illumination))
        self.compose_s[illumination.spec] = time.perf_counter() - t0
        return img

    def render(self, illumination) -> np.ndarray:
        r = self.renderer
        if illumination.pattern is None or not self.enabled:
            return r.render(illumination)
        check_illumination(r.rig, illumination)
        t0 = time.perf_counter()
        out = r.scene_lights_image() + self.hd_image(illumination)
        if illumination.lamps:   # the other lamps of the illumination, as their own ego image
            out += r.render_ego(replace(illumination, pattern=None, mask=None))
        r.stats.setup_s[illumination.spec] = self.compose_s[illumination.spec]
        r.stats.render_s[illumination.spec] = time.perf_counter() - t0
        return out

    def describe(self, illuminations) -> dict | None:
        """What camera_params.json records (known before rendering): the samples the module's light
        was traced with and which illuminations are relit; None where everything is a true render."""
        if not self.enabled:
            return None
        s = self.renderer.settings
        return {"hd_spp": self.spp, "hd_seed": ego_seed(s.seed),
                "relit": [i.spec for i in illuminations if i.pattern is not None]}

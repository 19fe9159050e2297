"""One trace for every ego lamp: the ego-lamp images of all of a frame's illuminations from one set
of camera paths.

With light groups (render/groups.py) each illumination adds its ego lamps' image to the shared
scene-lights image. Rendered one illumination at a time with Mitsuba's ``path`` integrator, the
checker (HD module) and the high beam (two lamps) each trace their own camera paths, and at every
vertex next-event estimation picks one lit lamp at random: the high beam needs twice the samples
for the pattern's noise (``RenderSettings.lamp_spp``), 9 traced samples per pixel at 3 per lamp.

Every ego lamp is a delta light (Mitsuba's ``projector``): no ray can hit one, so its whole
contribution to an image is next-event estimation at the path's vertices, and the estimate at a
vertex needs no random number (the direction to the lamp is fixed). :class:`EgoIntegrator` is
Mitsuba's path integrator for such lights (path.cpp, 3.9.1, as render/relight.py unrolls it) that
at every vertex evaluates *every* listed lamp - a shadow ray and a BSDF evaluation each, no random
choice - and returns each lamp's light as its own image (AOV channels). It draws path.cpp's
sample dimensions in path.cpp's order, so a lamp's channel is Mitsuba's own render with that lamp
the only light, same seed and spp, to float rounding (tests/test_ego_pass.py): each image is
unbiased, the high beam's has no lamp-choice noise, and the camera rays and bounces are traced once
for all illuminations, which share their noise (common random numbers, which render/renderer.py
already asked of the ego seed). The count of every trace of a frame is what the illumination with
the most lamps would get alone (``SceneRenderer.frame_ego_spp``): in the pattern ROI the noise is
the camera paths', so the high beam keeps its own render's paths and the pattern gets as many.

The HD module carries one pattern texture per trace: illuminations with different patterns (a
checker and its anti-glare masked version) get one trace each (:func:`plan`); illuminations
without a pattern join the first. Needs a JIT variant: in scalar_rgb a Python integrator would run
once per sample, so the renderer keeps one ``path`` render per illumination there.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..rig import HD_MODULE
from .path_steps import delta_light_path
from .settings import lit_lamps

_CLASSES: dict[str, type] = {}


@dataclass(frozen=True)
class Trace:
    """One trace: the illuminations it serves and the lamps it evaluates (HD module first, if lit)."""
    illuminations: tuple
    lamps: tuple[str, ...]


def texture_key(illumination):
    """What the HD module's texture depends on: its pattern and mask (None: the module is off)."""
    return None if illumination.pattern is None else (illumination.pattern, illumination.mask)


def traces_jointly(settings, variant: str) -> bool:
    """Whether ego images come from joint traces: light groups on, ``joint_ego`` on, a JIT variant."""
    return settings.light_groups and settings.joint_ego and not variant.startswith("scalar")


def plan(rig, illuminations) -> list[Trace]:
    """The traces that render these illuminations' ego images: one per distinct HD texture, the
    illuminations without a pattern in the first; an illumination that lights no lamp in none."""
    lit = {ill.spec: lit_lamps(rig, ill) for ill in illuminations}
    groups: dict[object, list] = {}
    for ill in illuminations:
        if lit[ill.spec]:
            groups.setdefault(texture_key(ill), []).append(ill)
    patterned = [key for key in groups if key is not None]
    if None in groups and patterned:   # the beams ride along with the first pattern
        groups[patterned[0]] = groups.pop(None) + groups[patterned[0]]
    order = [HD_MODULE, *rig.lamps]
    traces = []
    for ills in groups.values():
        names = {n for ill in ills for n in lit[ill.spec]}
        traces.append(Trace(tuple(ills), tuple(n for n in order if n in names)))
    return traces


def next_events(scene, ctx, si, bsdf, lamps, throughput, active) -> list:
    """Each lamp's next-event estimate at the vertex ``si``: shadow ray + BSDF (a delta light:
    MIS weight 1, and the 2D light sample is unused)."""
    import drjit as dr   # with Mitsuba: loaded only where a render runs
    import mitsuba as mi   # heavy and variant-bound: loaded only where a render runs

    out = []
    for lamp in lamps:
        ds, em_weight = lamp.sample_direction(si, mi.Point2f(0.5), active)
        lit = active & (ds.pdf != 0.0)
        lit &= ~scene.ray_test(si.spawn_ray_to(ds.p), lit)
        bsdf_val = bsdf.eval(ctx, si, si.to_local(ds.d), lit)
        out.append(dr.select(lit, throughput * bsdf_val * em_weight, 0.0))
    return out


def _integrator_class(mi):
    """The EgoIntegrator class of the active variant (``mi.SamplingIntegrator`` is the variant's)."""
    import drjit as dr   # with Mitsuba: loaded only where a render runs

    class EgoIntegrator(mi.SamplingIntegrator):
        """path.cpp for delta lights, every listed lamp evaluated at every vertex; lamp k's light
        is AOV channels 3k..3k+2 (RGB)."""

        def __init__(self, props=mi.Properties()):
            super().__init__(props)
            self.max_depth = 1
            self.lamps: list = []   # mi.Emitter objects, delta lights

        def aov_names(self):
            return [f"lamp{k}.{c}" for k in range(len(self.lamps)) for c in "RGB"]

        def sample(self, scene, sampler, ray, medium=None, active=True):
            light = [mi.Spectrum(0.0) for _ in self.lamps]

            def vertex(ctx, ray, si, throughput, active, active_next):
                bsdf = si.bsdf(ray)
                smooth = active_next & mi.has_flag(bsdf.flags(), mi.BSDFFlags.Smooth)
                # path.cpp's 2D light sample: a delta light does not use it, but drawing it keeps
                # path.cpp's sample dimensions (a one-lamp trace is Mitsuba's render, same seed)
                sampler.next_2d(active)
                for k, part in enumerate(next_events(scene, ctx, si, bsdf, self.lamps, throughput, smooth)):
                    light[k] += part
                return bsdf.sample(ctx, si, sampler.next_1d(active), sampler.next_2d(active), active)

            valid_ray = delta_light_path(scene, sampler, ray, active, self.max_depth, vertex)
            channels = []
            for part in light:
                part = dr.select(valid_ray, part, 0.0)
                channels += [part.x, part.y, part.z]
            return mi.Spectrum(0.0), valid_ray, channels

    return EgoIntegrator


def ego_integrator(lamps: list, max_depth: int):
    """An :class:`EgoIntegrator` of the active Mitsuba variant over ``lamps`` (mi.Emitter objects)."""
    import mitsuba as mi   # heavy and variant-bound: loaded only where a render runs

    variant = mi.variant()
    if variant not in _CLASSES:
        _CLASSES[variant] = _integrator_class(mi)
    integrator = _CLASSES[variant]()
    integrator.max_depth, integrator.lamps = int(max_depth), list(lamps)
    return integrator


def trace_lamps(scene, sensor, lamps: list, max_depth: int, spp: int, seed: int) -> list[np.ndarray]:
    """Each of ``lamps``' image (H, W, 3) float32 cd/m^2 from one trace at ``spp`` and ``seed``.
    The lamps must be on (their scale set); other emitters are never sampled."""
    import mitsuba as mi   # heavy and variant-bound: loaded only where a render runs

    integrator = ego_integrator(lamps, max_depth)
    img = np.asarray(mi.render(scene, sensor=sensor, integrator=integrator, spp=spp, seed=seed), np.float32)
    first = img.shape[-1] - 3 * len(lamps)   # the film's own channels (RGB) come first
    return [np.ascontiguousarray(img[..., first + 3 * k:first + 3 * k + 3]) for k in range(len(lamps))]

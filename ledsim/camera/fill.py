"""The hidden ambient fill: sky-like light that illuminates the scene but is never seen.

A Mitsuba emitter flagged ``Infinite | DeltaDirection`` (as the stock ``directional`` one): the
path tracer reaches it only by next-event estimation, so camera and BSDF rays never hit it and the
visible sky stays whatever the scene's environment is. Each light sample draws a random direction of
the upper hemisphere (world +z up) and returns radiance / pdf for it, with a shadow ray: an
unbiased estimate of a uniform sky of radiance E / pi, so an unoccluded horizontal plane receives
E lux, occluded surfaces less (buildings, trees and cars shade it like a real sky).

Directions mix cosine-weighted and uniform hemisphere sampling 50/50: the cosine lobe makes a
horizontal road noise-free, the uniform half bounds the weight (<= 4 E) for walls that face the
horizon (pure cosine sampling has unbounded weights there).

Use ``register()`` (after ``mi.set_variant``) before loading a scene with ``type="ledsim_fill"``.
Measured (docs/camera.md): no extra kernel, render time within noise of a constant environment.

Plain Mitsuba has no such plugin; an exported scene carries :func:`stock_dome` instead: stock
``directional`` emitters (delta directions too, so equally hidden from camera and BSDF rays), one
per cell of an equal-solid-angle grid of the upper hemisphere, each the irradiance of its cell of
the uniform sky. What is lost: a continuous sky becomes ``RINGS x AZIMUTHS`` hard shadows.
"""
from __future__ import annotations

import numpy as np

PLUGIN = "ledsim_fill"
RINGS, AZIMUTHS = 8, 16      # the stock dome: 128 directions, cells of 2 pi / 128 sr
SHADOW_DISTANCE_M = 1.0e4    # where the shadow ray ends: beyond any procedural map
_registered: set[str] = set()


def register() -> None:
    """Register the plugin for the current Mitsuba variant (idempotent)."""
    import mitsuba as mi   # heavy and variant-bound: loaded only where a render runs

    variant = mi.variant()
    if variant in _registered:
        return
    mi.register_emitter(PLUGIN, lambda props: _make_class(mi)(props))
    _registered.add(variant)


_classes: dict = {}


def _make_class(mi):
    variant = mi.variant()
    if variant in _classes:
        return _classes[variant]
    import drjit as dr   # with Mitsuba: loaded only where a render runs

    class HiddenFill(mi.Emitter):
        def __init__(self, props):
            super().__init__(props)
            self.lux = float(props.get("illuminance", 1.0))
            # opaque: a kernel input, not a literal baked into the code, so frames whose fill
            # differs share the render kernels (render/structure.py)
            self.illuminance = dr.opaque(mi.Float, self.lux)
            self.distance = float(props.get("distance", SHADOW_DISTANCE_M))
            self.m_flags = mi.EmitterFlags.Infinite | mi.EmitterFlags.DeltaDirection

        def sample_direction(self, it, sample, active=True):
            use_cos = sample.x < 0.5
            u = mi.Point2f(dr.select(use_cos, 2 * sample.x, 2 * sample.x - 1), sample.y)
            d = dr.select(use_cos, mi.warp.square_to_cosine_hemisphere(u), mi.warp.square_to_uniform_hemisphere(u))
            pdf = 0.5 * dr.maximum(d.z, 0.0) / dr.pi + 0.5 / (2 * dr.pi)
            # pdf 1 and delta: the integrator applies no MIS to this sample
            ds = mi.DirectionSample3f(it.p + d * self.distance, -d, mi.Point2f(0.0), it.time, mi.Float(1.0),
                                      mi.Bool(True), d, mi.Float(self.distance), self._ptr(mi))
            return ds, mi.Spectrum((self.illuminance / dr.pi) / pdf)

        def _ptr(self, mi):
            # vectorised variants wrap the emitter in an EmitterPtr array; scalar ones take it as is
            # (decided by the variant: once a vectorised variant was loaded, the alias module keeps
            # an EmitterPtr attribute in scalar mode too)
            return self if mi.variant().startswith("scalar") else mi.EmitterPtr(self)

        def pdf_direction(self, it, ds, active=True):
            return mi.Float(0.0)

        def eval(self, si, active=True):
            return mi.Spectrum(0.0)

        def sample_ray(self, time, sample1, sample2, sample3, active=True):
            raise NotImplementedError("ledsim_fill supports next-event estimation (path integrator) only")

        def bbox(self):
            return mi.ScalarBoundingBox3f()

        def to_string(self):
            return f"HiddenFill[illuminance={self.lux} lux]"

    _classes[variant] = HiddenFill
    return HiddenFill


def stock_dome(illuminance: float, rings: int = RINGS, azimuths: int = AZIMUTHS) -> tuple[np.ndarray, float]:
    """(directions the light travels (N, 3), world z up; irradiance of each, lux on a plane normal
    to it) of N = rings x azimuths directional lights that give a horizontal unoccluded plane
    ``illuminance`` lux, as the uniform sky of radiance E / pi does.

    Rings are equal bands of cos(zenith) (equal solid angle 2 pi / N per cell), each direction at
    its cell's centre, azimuths staggered by half a step from ring to ring. A cell holds
    L * 2 pi / N = 2 E / N of irradiance; on the horizontal plane the N cells give
    2 E / N * sum(cos zenith) = E exactly, since the ring centres' cosines average 1/2."""
    k = np.arange(rings)
    cos_z = np.repeat((k + 0.5) / rings, azimuths)
    phi = 2 * np.pi * (np.arange(azimuths)[None, :] + 0.5 * (k[:, None] % 2)) / azimuths
    sin_z = np.sqrt(1 - cos_z**2)
    toward_sky = np.stack([sin_z * np.cos(phi.ravel()), sin_z * np.sin(phi.ravel()), cos_z], axis=1)
    return -toward_sky, 2.0 * float(illuminance) / (rings * azimuths)

"""The steps of Mitsuba's ``path`` integrator (path.cpp) that ledsim's Python integrators share: the
joint ego trace (ego_pass.py) and the relight capture (relight.py) are :func:`delta_light_path`
with their own next-event estimate at each vertex, and both draw path's sample dimensions in
path's order, so their images equal Mitsuba's own at the same seed.
"""
from __future__ import annotations

RR_DEPTH = 5   # Mitsuba's path default; ledsim's scene integrator never sets rr_depth (render/scene.py)


def russian_roulette(sampler, depth: int, throughput, eta, active, active_next):
    """path.cpp's Russian roulette: one 1D sample per vertex, applied from RR_DEPTH on (every active
    lane is at depth + 1: invalid hits stop); returns the new throughput and active mask."""
    import drjit as dr   # with Mitsuba: loaded only where a render runs

    throughput_max = dr.max(throughput)
    rr_prob = dr.minimum(throughput_max * dr.square(eta), 0.95)
    rr_continue = sampler.next_1d(active) < rr_prob
    if depth + 1 >= RR_DEPTH:
        throughput = dr.select(active, throughput * dr.rcp(rr_prob), throughput)
        return throughput, active_next & rr_continue & (throughput_max != 0.0)
    return throughput, active_next & (throughput_max != 0.0)


def bounce(scene, sampler, si, bs, bsdf_weight, depth: int, max_depth: int, throughput, eta, valid_ray, active,
           active_next):
    """path.cpp's step from vertex ``depth`` to the next: the BSDF-sampled ray, throughput, eta, the
    path's valid flag, Russian roulette and (unless the path ends there) the next preliminary hit.
    Returns (ray, preliminary hit or None, throughput, eta, valid_ray, active)."""
    import drjit as dr   # with Mitsuba: loaded only where a render runs
    import mitsuba as mi   # heavy and variant-bound: loaded only where a render runs

    ray = si.spawn_ray(si.to_world(bs.wo))
    throughput = dr.select(active, throughput * bsdf_weight, throughput)
    eta = dr.select(active, eta * bs.eta, eta)
    valid_ray |= active & si.is_valid() & ~mi.has_flag(bs.sampled_type, mi.BSDFFlags.Null)
    throughput, active = russian_roulette(sampler, depth, throughput, eta, active, active_next)
    pi = scene.ray_intersect_preliminary(ray, False, active=active) if depth + 2 < max_depth else None
    return ray, pi, throughput, eta, valid_ray, active


def delta_light_path(scene, sampler, ray, active, max_depth: int, vertex):
    """path.cpp's loop for images whose only lights are delta lights (the ego lamps), which
    nothing can hit: ``vertex(ctx, ray, si, throughput, active, active_next)`` makes the vertex's
    next-event estimate (the caller keeps it) and returns the BSDF sample that continues the path,
    ``(bs, bsdf_weight)``. Returns the path's valid flag: path.cpp zeroes the paths that never met
    a non-null surface. The last iteration of path.cpp's loop would only add emission, and
    nothing a path can hit emits in these images: its ray is not traced."""
    import mitsuba as mi   # heavy and variant-bound: loaded only where a render runs

    ctx = mi.BSDFContext()
    ray = mi.Ray3f(ray)
    active = mi.Bool(active)
    throughput, eta = mi.Spectrum(1.0), mi.Float(1.0)
    valid_ray = mi.Bool(False)
    pi = scene.ray_intersect_preliminary(ray, True, active=active)   # coherent first bounce
    for depth in range(max_depth - 1):   # vertex k is path.cpp's loop iteration k
        si = pi.compute_surface_interaction(ray, mi.RayFlags.All, active)
        active_next = active & si.is_valid()   # depth + 1 < max_depth holds here
        bs, bsdf_weight = vertex(ctx, ray, si, throughput, active, active_next)
        ray, pi, throughput, eta, valid_ray, active = bounce(
            scene, sampler, si, bs, bsdf_weight, depth, max_depth, throughput, eta, valid_ray, active, active_next)
    return valid_ray

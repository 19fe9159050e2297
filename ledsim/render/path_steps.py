"""The steps of Mitsuba's ``path`` integrator (path.cpp) that ledsim's Python integrators share: the
joint ego trace (ego_pass.py) and the relight capture (relight.py) both draw path's sample
dimensions in path's order through these, so their images equal Mitsuba's own at the same seed.
"""
from __future__ import annotations

RR_DEPTH = 5   # Mitsuba's path default; ledsim's scene integrator never sets rr_depth (render/scene.py)


def russian_roulette(sampler, depth: int, throughput, eta, active, active_next):
    """path.cpp's Russian roulette: one 1D sample per vertex, applied from RR_DEPTH on (every active
    lane is at depth + 1: invalid hits stop); returns the new throughput and active mask."""
    import drjit as dr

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
    import drjit as dr
    import mitsuba as mi

    ray = si.spawn_ray(si.to_world(bs.wo))
    throughput = dr.select(active, throughput * bsdf_weight, throughput)
    eta = dr.select(active, eta * bs.eta, eta)
    valid_ray |= active & si.is_valid() & ~mi.has_flag(bs.sampled_type, mi.BSDFFlags.Null)
    throughput, active = russian_roulette(sampler, depth, throughput, eta, active, active_next)
    pi = scene.ray_intersect_preliminary(ray, False, active=active) if depth + 2 < max_depth else None
    return ray, pi, throughput, eta, valid_ray, active

"""Mitsuba's pixel samplers and the sample counts ledsim gives them (plain Python: the renderer, the
dataset config and the scene export share these names without loading Mitsuba).

``ldsampler`` (default; low-discrepancy (0,2)-sequences per pixel) gave the lowest error at equal
CPU time on ledsim's street frames (benchmarks/bench_quality.py; numbers in docs/benchmarks.md). It
takes only powers of four (4, 16, 64, 256): a count in between is rounded to the nearest power of four (in log; ties round down, so 32 -> 16,
8 -> 4), where Mitsuba itself would round up and warn on every render. ``multijitter``
stratifies on an a x b grid (a = floor(sqrt(n)), b = ceil(n / a): 32 -> 35, 5 -> 6).
``independent`` is plain Monte Carlo, what ledsim used before; it takes any count.
:func:`effective_spp` is the count ledsim renders and records (camera_params.json ``spp``); the
renderer asks for it through ``RenderSettings.samples``, which owns the sampler and the counts.
"""
from __future__ import annotations

import math

from .errors import LedsimError

SAMPLERS = ("ldsampler", "multijitter", "independent")
DEFAULT_SAMPLER = "ldsampler"


def check_sampler(name: str) -> str:
    if name not in SAMPLERS:
        raise LedsimError(f"unknown sampler {name!r} (choose from {', '.join(SAMPLERS)})")
    return name


def effective_spp(sampler: str, spp: int, at_least: bool = False) -> int:
    """The sample count ledsim renders for ``spp``: one the sampler takes as it is (checked
    against Mitsuba in the tests). ``at_least``: never fewer than ``spp`` (ldsampler rounds up)."""
    check_sampler(sampler)
    spp = max(int(spp), 1)
    if sampler == "multijitter":
        a = math.isqrt(spp)
        return a * -(-spp // a)
    if sampler == "ldsampler":
        lower = 4 ** max(int(math.floor(math.log(spp, 4) + 1e-9)), 1)
        if lower == spp or (spp * spp <= lower * lower * 4 and not at_least and spp > 4):
            return lower                                       # nearest in log, ties down
        return lower if spp < 4 else lower * 4
    return spp

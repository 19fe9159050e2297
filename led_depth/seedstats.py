"""Statistics over training seeds: mean +- std of a metric, and Welch's t between two configurations.

Every comparison of the reproduction and the factor study goes through these two functions, so a
number in a report means the same thing wherever it appears.
"""
from __future__ import annotations

import math


def mean_std(values) -> tuple[float, float, int]:
    """(mean, sample std, n) of the values that are numbers; (nan, nan, 0) when there are none."""
    v = [x for x in values if x is not None and not math.isnan(x)]
    if not v:
        return math.nan, math.nan, 0
    m = sum(v) / len(v)
    s = math.sqrt(sum((x - m) ** 2 for x in v) / (len(v) - 1)) if len(v) > 1 else 0.0
    return m, s, len(v)


def compare(p, h) -> dict:
    """Relative change of mean p over mean h, and Welch's t statistic of the seed means (|t| > ~2.8 with
    3 + 3 seeds is a difference beyond seed noise); {} until both have a value. p, h: (mean, std, n)."""
    if not (p[2] and h[2]):
        return {}
    se = math.sqrt(p[1] ** 2 / p[2] + h[1] ** 2 / h[2]) if p[2] > 1 and h[2] > 1 else math.nan
    return {"relative_change": p[0] / h[0] - 1.0,
            "welch_t": (p[0] - h[0]) / se if se and not math.isnan(se) and se > 0 else math.nan}

"""A scene's kernel structure, and the padding that lets frames of a map share render kernels.

drjit compiles a render kernel for the *structure* of a scene - how many shapes, area lights and
lamps of each kind it holds, and which materials (BSDF objects) exist - not for its values:
vertex positions, radiances, weights and textures are kernel inputs. Two procedural frames of one
map differ in that structure (a car more, a street light fewer), so each new frame compiled two
new render kernels, while the same frame loaded again compiled none (benchmarks/bench_frame_kernels.py).

:func:`kernel_structure` rounds a description's counts up to a few capacities (steps of sqrt 2)
and the loader (render/scene.py) fills the gap with inert entries: a one-triangle mesh far below
the world per missing shape, one of each material the frame does not use among them (an area light of radiance 0 and sampling weight 0 per missing area
light), a projector of scale 0 and weight 0 per missing lamp of a kind. Inert: no camera or
shadow ray reaches the padding, a zero weight adds exactly nothing to the emitter distribution's
sums and is never picked, so a padded scene renders the same image as the bare one to float
rounding (tests/test_frame_kernels.py). Frames whose counts fall in the same steps then reuse the
kernels of the first. The structure is a function of the frame alone, so output bytes still
depend only on (config, frame).
"""
from __future__ import annotations

import math
from collections import Counter
from dataclasses import dataclass

import numpy as np

SMALLEST_CAPACITY = 8
LAMP_KINDS = ("low_beam", "street", "tail")   # scenes/lights.lamp_texture's kinds
FILL_MATERIAL = "asphalt"   # of the pad shapes beyond one per unused material
# far below any map's ground: no camera, shadow or bounce ray of a scene reaches it
PAD_DEPTH_M = -1.0e4
PAD_TRIANGLE = np.array([[0.0, 0.0, PAD_DEPTH_M], [0.01, 0.0, PAD_DEPTH_M], [0.0, 0.01, PAD_DEPTH_M]], np.float32)
PAD_FACES = np.array([[0, 1, 2]], np.int32)


def capacity(count: int) -> int:
    """The smallest step of SMALLEST_CAPACITY x sqrt(2)^k that holds ``count``: at most 41 %
    padding, and a map's frames fall into a few steps."""
    if count <= SMALLEST_CAPACITY:
        return SMALLEST_CAPACITY
    k = math.ceil(2 * math.log2(count / SMALLEST_CAPACITY) - 1e-9)
    step = round(SMALLEST_CAPACITY * 2 ** (k / 2))
    return step if step >= count else round(SMALLEST_CAPACITY * 2 ** ((k + 1) / 2))


@dataclass(frozen=True)
class KernelStructure:
    """Capacities of a padded scene: plain shapes, area-light shapes, lamps per kind."""
    shapes: int
    area_lights: int
    lamps: tuple[tuple[str, int], ...]


@dataclass(frozen=True)
class Padding:
    """What a description lacks of its structure: one plain pad shape per material listed (every
    material the description does not use comes first: the BSDFs a scene holds are structure too),
    dark area lights, lamps per kind."""
    materials: tuple[str, ...]
    area_lights: int
    lamps: tuple[tuple[str, int], ...]


def _counts(spec) -> tuple[int, int, Counter, list[str]]:
    """Plain shapes, area-light shapes, lamps per kind, and the materials of MATERIALS it lacks."""
    from ..scenes.materials import MATERIALS

    lit = sum(s.emission is not None for s in spec.shapes)
    used = {s.material for s in spec.shapes}
    return len(spec.shapes) - lit, lit, Counter(lamp.kind for lamp in spec.lamps), \
        [m for m in MATERIALS if m not in used]


def kernel_structure(spec) -> KernelStructure:
    """The padded structure of a procedural description: every count rounded up by :func:`capacity`
    (plain shapes with room for a pad per unused material), every lamp kind present (a frame
    without street lights has their kernel structure too)."""
    plain, lit, kinds, unused = _counts(spec)
    # + 1: at least one pad of each sort in every scene - a one-triangle mesh (lit or not) and a
    # dark lamp are callees of their own, and a frame without them would lack their code
    return KernelStructure(capacity(plain + len(unused) + 1), capacity(lit + 1),
                           tuple((kind, capacity(kinds.get(kind, 0) + 1)) for kind in sorted({*LAMP_KINDS, *kinds})))


def padding(spec) -> Padding:
    """The inert entries that bring ``spec`` to its :func:`kernel_structure`."""
    structure = kernel_structure(spec)
    plain, lit, kinds, unused = _counts(spec)
    fill = unused + [FILL_MATERIAL] * (structure.shapes - plain - len(unused))
    return Padding(tuple(fill), structure.area_lights - lit,
                   tuple((kind, n - kinds.get(kind, 0)) for kind, n in structure.lamps))

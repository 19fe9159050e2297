"""A scene's kernel structure, and the padding that lets frames of a map share render kernels.

drjit compiles a render kernel for the *structure* of a scene - how many shapes, area lights and
lamps of each kind it holds, and which BSDF objects live in the process (a virtual call dispatches
over every live object of its class, not over the scene's; ledsim keeps one per material for the
process: render/scene.py) - not for its values: vertex positions, radiances, weights, textures and
every per-frame number ledsim hands the kernels (the hidden fill's illuminance, the poses in the
ground truth) are kernel inputs, made opaque where they would otherwise be literals. Two
procedural frames of one map differ in that structure (a car more, a street light fewer), so each
new frame compiled two new render kernels, while the same frame loaded again compiled none
(benchmarks/bench_frame_kernels.py).

:func:`kernel_structure` rounds a description's counts up to a few capacities (powers of two)
and the loader (render/scene.py) fills the gap with inert entries: a one-triangle mesh far below
the world per missing shape, all of them sharing one pad BSDF (an area light of radiance 0 and
sampling weight 0 per missing area light), a projector of scale 0 and weight 0 per missing lamp of
a kind; a padded scene is loaded on one thread (Mitsuba's parallel loader launches its set-up
kernels in a varying order). Inert: no camera or shadow ray reaches the padding, a zero weight
adds exactly nothing to the emitter distribution's sums and is never picked, so a padded scene
renders the same image as the bare one to float rounding (tests/test_frame_kernels.py). The
first padded load also makes every material a procedural map can draw
(scenes/materials.procedural_materials), in one order, so no later frame brings a new BSDF
object. Frames whose counts fall in the same steps then reuse the kernels of the first: no
render, load or ground-truth kernel compiles. The structure is a function of the frame alone,
so output bytes still depend only on (config, frame).
"""
from __future__ import annotations

from collections import Counter
from dataclasses import dataclass

import numpy as np

SMALLEST_CAPACITY = 8
LAMP_KINDS = ("low_beam", "street", "tail")   # scenes/lights.lamp_texture's kinds
# far below any map's ground: no camera, shadow or bounce ray of a scene reaches it
PAD_DEPTH_M = -1.0e4
PAD_TRIANGLE = np.array([[0.0, 0.0, PAD_DEPTH_M], [0.01, 0.0, PAD_DEPTH_M], [0.0, 0.01, PAD_DEPTH_M]], np.float32)
PAD_FACES = np.array([[0, 1, 2]], np.int32)


def capacity(count: int) -> int:
    """The smallest power of two from SMALLEST_CAPACITY (8, 16, 32, ...) that holds ``count``: pads
    are cheap (a triangle, a zero weight), and coarse steps put a map's frames in few structures."""
    step = SMALLEST_CAPACITY
    while step < count:
        step *= 2
    return step


@dataclass(frozen=True)
class KernelStructure:
    """Capacities of a padded scene: plain shapes, area-light shapes, lamps per kind."""
    shapes: int
    area_lights: int
    lamps: tuple[tuple[str, int], ...]


@dataclass(frozen=True)
class Padding:
    """What a description lacks of its structure: plain pad shapes, dark area lights, lamps per kind."""
    shapes: int
    area_lights: int
    lamps: tuple[tuple[str, int], ...]


def _counts(spec) -> tuple[int, int, Counter]:
    """Plain shapes, area-light shapes, lamps per kind."""
    lit = sum(s.emission is not None for s in spec.shapes)
    return len(spec.shapes) - lit, lit, Counter(lamp.kind for lamp in spec.lamps)


def kernel_structure(spec) -> KernelStructure:
    """The padded structure of a procedural description: every count rounded up by :func:`capacity`,
    every lamp kind present (a frame without street lights has their structure too)."""
    plain, lit, kinds = _counts(spec)
    # + 1: at least one pad of each sort in every scene - a pad (a one-triangle mesh, lit or not,
    # a dark lamp) is a callee of its own, and a scene without it would lack its code
    lamps = tuple((kind, capacity(kinds.get(kind, 0) + 1)) for kind in sorted({*LAMP_KINDS, *kinds}))
    return KernelStructure(capacity(plain + 1), capacity(lit + 1), lamps)


def padding(spec) -> Padding:
    """The inert entries that bring ``spec`` to its :func:`kernel_structure`."""
    structure = kernel_structure(spec)
    plain, lit, kinds = _counts(spec)
    return Padding(structure.shapes - plain, structure.area_lights - lit,
                   tuple((kind, n - kinds.get(kind, 0)) for kind, n in structure.lamps))

"""Plain-Mitsuba helpers (no ledsim rig): quick renders and per-pixel-centre segmentation of an
exported scene. Used by the tests and as a fallback preview; ``ledsim render`` is the real renderer.
"""
from __future__ import annotations

import os
from pathlib import Path

import numpy as np

from ..camera.fill import register
from ..semantics import SKY, instance_numbers, load_sidecar, resolve_labels
from .annotations import camera_from_pose

DEFAULT_LLVM = "/usr/lib/x86_64-linux-gnu/libLLVM-19.so"


def mitsuba(variant: str = "llvm_ad_rgb"):
    if "DRJIT_LIBLLVM_PATH" not in os.environ and Path(DEFAULT_LLVM).exists():
        os.environ["DRJIT_LIBLLVM_PATH"] = DEFAULT_LLVM
    import mitsuba as mi   # heavy and variant-bound: loaded only where a render runs
    if mi.variant() != variant:
        mi.set_variant(variant)
    register()  # night-sky scenes hold ledsim's hidden-fill emitter
    return mi


def load(xml, **params):
    mi = mitsuba()
    xml = Path(xml)
    return mi.load_file(str(xml), optimize=False, **{k: v for k, v in params.items()})


def render(xml, width=64, height=36, spp=4, seed=0) -> np.ndarray:
    mi = mitsuba()
    scene = load(xml, width=width, height=height, spp=spp)
    return np.array(mi.render(scene, seed=seed), dtype=np.float32)


def segment(xml, width, height):
    """(instance uint16, semantic uint8, {id: key}, camera dict) from one ray per pixel centre."""
    import drjit as dr   # with Mitsuba: loaded only where a render runs
    mi = mitsuba()
    scene = load(xml, width=width, height=height, spp=1)
    sensor = scene.sensors()[0]
    idx = dr.arange(mi.UInt32, width * height)
    pos = mi.Point2f((mi.Float(idx % width) + 0.5) / width, (mi.Float(idx // width) + 0.5) / height)
    ray, _ = sensor.sample_ray(0.0, 0.5, pos, mi.Point2f(0.5, 0.5))
    si = scene.ray_intersect(ray)
    hit = np.array(dr.reinterpret_array(mi.UInt32, si.shape)).astype(np.int64)
    valid = np.array(si.is_valid())
    shapes = scene.shapes()
    reg = [int(dr.reinterpret_array(mi.UInt32, mi.ShapePtr(s))[0]) for s in shapes]
    ids = [s.id() for s in shapes]
    labels = resolve_labels(ids, load_sidecar(xml))
    numbers = instance_numbers(labels)
    reg_arr = np.array(reg, np.int64)
    order = np.argsort(reg_arr)
    inst_of = np.array([numbers.get(labels[i].instance, 0) for i in ids], np.uint16)[order]
    sem_of = np.array([labels[i].semantic_id for i in ids], np.uint8)[order]
    pos_ = np.clip(np.searchsorted(reg_arr[order], hit), 0, len(order) - 1)
    known = reg_arr[order][pos_] == hit
    inst = np.where(known, inst_of[pos_], 0).astype(np.uint16)
    sem = np.where(known, sem_of[pos_], 0).astype(np.uint8)
    inst[~valid] = 0
    sem[~valid] = SKY
    c2w = np.array(sensor.world_transform().matrix, float).reshape(4, 4)
    cam = camera_from_pose(c2w, width, height, float(mi.traverse(sensor).get("x_fov", [120.0])[0])
                           if "x_fov" in mi.traverse(sensor).keys() else 120.0)
    return inst.reshape(height, width), sem.reshape(height, width), {v: k for k, v in numbers.items()}, cam

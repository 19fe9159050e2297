"""Frames of the ledsim / NSDD layout and a torch Dataset over them.

Layout: ``ROOT/<illumination>/<split>/<map>/<modality>/<frame>.<ext>`` with modalities
``ldr_color/<n>.png`` (8-bit RGB), ``distance_to_image_plane/<n>.exr`` (float32 channel ``Y``,
metres, inf for sky) and, from ledsim, ``headlight_uv/<n>.exr`` (``U``, ``V``, ``visible``) and
``semantic_segmentation/<n>.png`` (8-bit class ids, :mod:`ledsim.semantics`).

Image and depth are paired by frame stem, never by sorted position: a frame whose depth (or
image) is missing is refused with an error naming it (the official loader would silently shift
every later pair).
"""
from __future__ import annotations

import random
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch
from torch.utils.data import Dataset

from ledsim.errors import LedsimError
from ledsim.io import read_exr, read_png

from .errors import LedDepthError
from .masks import road_user_pixels
from .protocol import Protocol

IMAGE_DIR, DEPTH_DIR, UV_DIR = "ldr_color", "distance_to_image_plane", "headlight_uv"
SEMANTIC_DIR = "semantic_segmentation"
CAMERA_DIR = "camera_params"
IMAGE_EXT, DEPTH_EXT = (".png", ".jpg", ".jpeg"), (".exr",)


@dataclass(frozen=True)
class Sample:
    """One dataset item: the file paths of one frame under one illumination folder (a dataset
    frame, a ledsim render, is the scene; its samples are its images under each illumination)."""
    illumination: str
    split: str
    map: str
    stem: str
    image: Path
    depth: Path
    uv: Path | None = None
    semantic: Path | None = None

    @property
    def key(self) -> tuple[str, str, str]:
        """Identifies the scene independently of the illumination."""
        return self.split, self.map, self.stem

    def __str__(self):
        return f"{self.illumination}/{self.split}/{self.map}/frame {self.stem}"


def _stem_key(stem: str):
    return (0, int(stem), "") if stem.isdigit() else (1, 0, stem)


def _files(folder: Path, exts) -> dict[str, Path]:
    if not folder.is_dir():
        return {}
    return {p.stem: p for p in folder.iterdir()
            if p.suffix.lower() in exts and not p.name.startswith(".")}


def list_illuminations(root) -> list[str]:
    root = Path(root)
    return sorted(p.name for p in root.iterdir() if p.is_dir() and not p.name.startswith("."))


def index_frames(root, illumination: str, split: str, *, maps=None, require_uv: bool = False,
                 require_semantic: bool = False) -> list[Sample]:
    """Every frame of ``ROOT/<illumination>/<split>/*/``, paired by stem, in (map, frame) order."""
    root = Path(root)
    if not root.is_dir():
        raise LedDepthError("dataset root not found", source=str(root))
    base = root / illumination / split
    if not base.is_dir():
        have = ", ".join(list_illuminations(root)) or "none"
        raise LedDepthError(f"no folder {illumination}/{split} (illuminations here: {have})", source=str(root))
    map_dirs = sorted(p for p in base.iterdir() if p.is_dir() and not p.name.startswith("."))
    if maps is not None:
        map_dirs = [p for p in map_dirs if p.name in set(maps)]
    frames: list[Sample] = []
    for mdir in map_dirs:
        images, depths = _files(mdir / IMAGE_DIR, IMAGE_EXT), _files(mdir / DEPTH_DIR, DEPTH_EXT)
        if not images and not depths:
            continue
        for stem in sorted(set(images) ^ set(depths), key=_stem_key):
            missing = (f"{DEPTH_DIR}/{stem}.exr" if stem in images else f"{IMAGE_DIR}/{stem}.png")
            raise LedDepthError(f"frame {stem} has no {missing} (image and depth are paired by frame "
                                f"stem; fix or remove the frame)", source=str(mdir))
        uvs = _files(mdir / UV_DIR, (".exr",))
        semantics = _files(mdir / SEMANTIC_DIR, (".png",))
        for stem in sorted(images, key=_stem_key):
            uv, sem = uvs.get(stem), semantics.get(stem)
            if require_uv and uv is None:
                raise LedDepthError(f"frame {stem} has no {UV_DIR}/{stem}.exr (needed by the 'lit' mask)",
                                    source=str(mdir))
            if require_semantic and sem is None:
                raise LedDepthError(f"frame {stem} has no {SEMANTIC_DIR}/{stem}.png (needed by the 'road_users' "
                                    f"mask)", source=str(mdir))
            frames.append(Sample(illumination, split, mdir.name, stem, images[stem], depths[stem], uv, sem))
    if not frames:
        raise LedDepthError(f"no frames ({IMAGE_DIR}/*.png with {DEPTH_DIR}/*.exr) under {illumination}/{split}",
                            source=str(root))
    return frames


def subset(frames: list[Sample], fraction: float = 1.0, *, seed: int = 0) -> list[Sample]:
    """A random ``fraction`` of the frames (at least one), in their original order.

    Subsets of one seed are nested (the 10 % set is inside the 20 % set, ...), so a data-efficiency
    curve only adds data from point to point."""
    if not 0.0 < fraction <= 1.0:
        raise LedDepthError(f"training fraction must be in (0, 1], not {fraction}")
    if fraction >= 1.0:
        return list(frames)
    n = max(1, int(round(fraction * len(frames))))
    order = list(range(len(frames)))
    random.Random(seed).shuffle(order)
    keep = sorted(order[:n])
    return [frames[i] for i in keep]


def mixed_frames(root, split: str, *, hb_share: float, hb: str = "HB", pattern: str = "Pattern",
                 seed: int = 0, maps=None) -> list[Sample]:
    """Mixed-domain set of a fixed size: each scene once, from ``hb`` with share ``hb_share``.

    Scenes present under both illuminations are split between them (a random ``hb_share`` of the
    scenes come from ``hb``, the rest from ``pattern``), so the set size stays that of one domain
    and no scene is seen twice (paper Fig. 6c).
    """
    if not 0.0 <= hb_share <= 1.0:
        raise LedDepthError(f"HB share must be in [0, 1], not {hb_share}")
    a = {f.key: f for f in index_frames(root, hb, split, maps=maps)} if hb_share > 0 else {}
    b = {f.key: f for f in index_frames(root, pattern, split, maps=maps)} if hb_share < 1 else {}
    keys = sorted(set(a) & set(b)) if a and b else sorted(a or b)
    if not keys:
        raise LedDepthError(f"no scene is present under both {hb} and {pattern} in split {split}",
                            source=str(root))
    order = list(range(len(keys)))
    random.Random(seed).shuffle(order)
    n_hb = int(round(hb_share * len(keys)))
    from_hb = set(order[:n_hb])
    return [(a if i in from_hb else b)[k] for i, k in enumerate(keys)]


def even_mix(root, illuminations, split: str, *, seed: int = 0, maps=None, require_uv: bool = False) -> list[Sample]:
    """Each scene once, from the ``illuminations`` in equal shares (a random 1/k of the scenes from
    each, to one frame): the pattern study's mixed training set, e.g. checker0.5 / 0.25 / 0.125."""
    sets = [{f.key: f for f in index_frames(root, i, split, maps=maps, require_uv=require_uv)} for i in illuminations]
    keys = sorted(set.intersection(*(set(s) for s in sets)))
    if not keys:
        raise LedDepthError(f"no scene is present under every one of {', '.join(illuminations)} in split {split}",
                            source=str(root))
    order = list(range(len(keys)))
    random.Random(seed).shuffle(order)
    return [sets[order[i] % len(sets)][k] for i, k in enumerate(keys)]


def split_frames(root, illumination: str, split: str, *, seed: int = 0, require_uv: bool = False) -> list[Sample]:
    """The frames of one illumination folder, or of several joined by ',' evenly mixed (:func:`even_mix`)."""
    names = [n.strip() for n in illumination.split(",")]
    if len(names) == 1:
        return index_frames(root, illumination, split, require_uv=require_uv)
    return even_mix(root, names, split, seed=seed, require_uv=require_uv)


def check_depth(depth: np.ndarray, frame) -> None:
    """Refuse depth that no renderer or sensor means: NaN or negative metres.

    Sky is +inf (or anything past max_depth) and is capped as the paper does; NaN or a negative
    distance is broken data, and clamping it would train on made-up depth without a word.
    """
    nan = int(np.isnan(depth).sum())
    neg = int((depth < 0).sum())
    if nan or neg:
        what = " and ".join(t for t in (f"{nan} NaN" if nan else "", f"{neg} negative" if neg else "") if t)
        raise LedDepthError(f"{frame}: depth has {what} pixel(s) of {depth.size} (sky must be inf; "
                            f"'ledsim dataset verify' lists every such frame); fix or remove the frame",
                            source=str(getattr(frame, "depth", "")) or None)


def frame_window(f: Sample) -> dict | None:
    """The ``window`` record of the frame's camera_params.json (ledsim's pre-windowed data), if any."""
    import json

    path = f.image.parent.parent / CAMERA_DIR / f"{f.stem}.json"
    try:
        return json.loads(path.read_text()).get("window") if path.is_file() else None
    except (OSError, ValueError, AttributeError) as exc:
        raise LedDepthError(f"unreadable camera params ({exc})", source=str(path)) from None


def window_info(frames: list[Sample] | None, protocol: Protocol) -> dict:
    """For a run's config.json: whether the frames come pre-windowed (first frame; None: unknown)."""
    from PIL import Image

    if not frames:
        return {"prewindowed": None, "window": None}
    window = frame_window(frames[0])
    with Image.open(frames[0].image) as im:
        w, h = im.size
    return {"prewindowed": protocol.is_prewindowed(h, w, window), "window": window}


EXTRAS = ("normals", "semantics", "K")   # what DepthDataset(extra=...) adds to a sample
NORMALS_DIR = "normals"


class DepthDataset(Dataset):
    """Yields dicts ``image`` (3,h,w float in [0,1]), ``depth`` (1,h,w metres, capped),
    ``valid`` (1,h,w bool), ``lit`` (1,h,w bool; all False when no headlight_uv), ``index``, and
    with ``with_road_users`` ``road_users`` (1,h,w bool: other road users' pixels).

    On request (``extra``, any of :data:`EXTRAS`): ``normals`` (3,h,w float, camera frame, OpenCV
    axes, bilinearly resized so not exactly unit length; 0 for sky), ``semantics`` (1,h,w int64
    class ids of ledsim.semantics, nearest neighbour), ``K`` (3,3 float: the sample's intrinsics
    after the crop and resize, from camera_params.json). ``pair_with``: another illumination
    folder; ``pair_image`` is the same frame under it (through the same ``inputs``)."""

    def __init__(self, frames: list[Sample], protocol: Protocol | None = None, *, with_lit: bool = False,
                 with_road_users: bool = False, inputs=None, extra=(), pair_with: str | None = None):
        """``inputs``: a led_depth.inputs.InputLoader making the image from the HDR components
        (None: ldr_color as written)."""
        self.frames = list(frames)
        self.protocol = protocol or Protocol()
        self.with_lit = with_lit
        self.with_road_users = with_road_users   # reads the semantic modality only when asked
        self.inputs = inputs
        if not isinstance(extra, (str, list, tuple)):
            raise LedDepthError(f"extra must be a list of {', '.join(EXTRAS)}, not {extra!r}")
        extra = (extra,) if isinstance(extra, str) else tuple(extra)
        unknown = [e for e in extra if not isinstance(e, str) or e not in EXTRAS]
        if unknown:
            raise LedDepthError(f"unknown extra {', '.join(map(repr, unknown))} (extras: {', '.join(EXTRAS)})")
        if pair_with is not None and (not isinstance(pair_with, str) or not pair_with or "/" in pair_with):
            raise LedDepthError(f"pair_with must be an illumination folder name, not {pair_with!r}")
        self.extra, self.pair_with = extra, pair_with

    def __len__(self):
        return len(self.frames)

    def _image(self, f: Sample) -> np.ndarray:
        try:
            return read_png(f.image) if self.inputs is None else self.inputs.image(f)
        except LedsimError as exc:
            raise LedDepthError(f"{f}: {exc}") from None

    def __getitem__(self, i: int) -> dict:
        f = self.frames[i]
        img = self._image(f)
        try:
            chans = read_exr(f.depth)
        except LedsimError as exc:
            raise LedDepthError(f"{f}: {exc}") from None
        if "Y" not in chans:
            raise LedDepthError(f"depth has no channel 'Y' (has {', '.join(chans)})", source=str(f.depth))
        depth = chans["Y"]
        check_depth(depth, f)
        if img.shape[:2] != depth.shape[:2]:
            raise LedDepthError(f"{f}: image is {img.shape[1]}x{img.shape[0]} but depth is "
                                f"{depth.shape[1]}x{depth.shape[0]}")
        p = self.protocol.for_frame(*depth.shape[:2], frame_window(f))   # no second crop of a window
        d, valid = p.depth(depth)
        out = {"image": p.image(img), "depth": d, "valid": valid, "index": i}
        if self.with_lit:
            if f.uv is None:
                raise LedDepthError(f"{f}: no {UV_DIR}/{f.stem}.exr for the 'lit' mask")
            uv = read_exr(f.uv)
            if "visible" not in uv:
                raise LedDepthError("headlight_uv has no channel 'visible'", source=str(f.uv))
            out["lit"] = p.binary(uv["visible"])
        else:
            out["lit"] = torch.zeros_like(valid)
        if self.with_road_users:
            out["road_users"] = p.binary(road_user_pixels(self._semantic(f, depth.shape[:2], "the 'road_users' mask")))
        out.update(self._extras(f, p, depth.shape[:2]))
        return out

    def _semantic(self, f: Sample, shape, needed_by: str) -> np.ndarray:
        if f.semantic is None:
            raise LedDepthError(f"{f}: no {SEMANTIC_DIR}/{f.stem}.png for {needed_by}")
        try:
            sem = read_png(f.semantic)
        except LedsimError as exc:
            raise LedDepthError(f"{f}: {exc}") from None
        if sem.shape != tuple(shape):
            raise LedDepthError(f"{f}: semantic segmentation must be one {shape[1]}x{shape[0]} "
                                f"channel of class ids, not shape {sem.shape}", source=str(f.semantic))
        return sem

    def _extras(self, f: Sample, p: Protocol, shape) -> dict:
        """The ``extra`` modalities and the ``pair_with`` image of one frame, transformed like its depth."""
        out = {}
        if "normals" in self.extra:
            path = f.image.parent.parent / NORMALS_DIR / f"{f.stem}.exr"
            if not path.is_file():
                raise LedDepthError(f"{f}: no {NORMALS_DIR}/{f.stem}.exr (asked for by extra 'normals')")
            n = read_exr(path)
            if not {"R", "G", "B"} <= set(n) or n["R"].shape != tuple(shape):
                raise LedDepthError(f"normals must be {shape[1]}x{shape[0]} channels R, G, B", source=str(path))
            out["normals"] = p.image(np.stack([n["R"], n["G"], n["B"]], -1))
        if "semantics" in self.extra:
            out["semantics"] = p.labels(self._semantic(f, shape, "extra 'semantics'"))
        if "K" in self.extra:
            out["K"] = p.intrinsics(frame_camera(f)["K"], *shape)
        if self.pair_with is not None:
            out["pair_image"] = p.image(self._image(paired_sample(f, self.pair_with)))
        return out


def frame_camera(f: Sample) -> dict:
    """The frame's camera_params.json (K, poses, window), or LedDepthError naming what is missing."""
    import json

    path = f.image.parent.parent / CAMERA_DIR / f"{f.stem}.json"
    try:
        cam = json.loads(path.read_text())
        np.asarray(cam["K"], float).reshape(3, 3)
        return cam
    except (OSError, ValueError, KeyError, TypeError) as exc:
        raise LedDepthError(f"{f}: no usable {CAMERA_DIR}/{f.stem}.json for extra 'K' ({type(exc).__name__}: {exc})",
                            source=str(path)) from None


def paired_sample(f: Sample, illumination: str) -> Sample:
    """The same scene under another illumination folder (its image must be there)."""
    import dataclasses

    image = f.image.parents[4] / illumination / f.split / f.map / IMAGE_DIR / f.image.name
    if not image.is_file():
        raise LedDepthError(f"{f}: no {illumination}/{f.split}/{f.map}/{IMAGE_DIR}/{f.image.name} to pair with")
    return dataclasses.replace(f, illumination=illumination, image=image)


class InMemory(Dataset):
    """Caches another dataset's samples (small sets, tests, benchmarks)."""

    def __init__(self, ds: Dataset):
        self.items = [ds[i] for i in range(len(ds))]
        self.frames = getattr(ds, "frames", None)

    def __len__(self):
        return len(self.items)

    def __getitem__(self, i):
        return self.items[i]


def write_synthetic(root, *, illuminations=("HB", "Pattern"), splits=("train", "val", "test"),
                    maps=("town0",), frames: int = 4, size=(48, 64), seed: int = 0, uv: bool = True) -> Path:
    """A tiny dataset in the NSDD layout from numpy (tests, demos, benchmarks).

    Depth is a ground plane (depth grows towards the horizon, sky = inf above it) with a box
    standing at a random distance; the image is a shading of the depth, plus a checkerboard where
    the headlight "lights" (Pattern) or a smooth beam (HB), so depth is learnable from the image.
    """
    from ledsim.io import write_exr, write_png
    root = Path(root)
    h, w = size
    rng = np.random.default_rng(seed)
    yy, xx = np.mgrid[0:h, 0:w].astype(np.float32)
    horizon = 0.4 * h
    for split in splits:
        for m in maps:
            for k in range(frames):
                depth = np.full((h, w), np.inf, np.float32)
                below = yy > horizon
                depth[below] = (1.5 * h / (yy[below] - horizon + 1e-3)).clip(max=150.0)
                x0 = rng.integers(0, w // 2)
                bw, z = rng.integers(w // 6, w // 3), rng.uniform(4.0, 40.0)
                top = int(horizon - rng.integers(2, h // 4))
                bottom = int(horizon + 1.5 * h / z)
                box = (xx >= x0) & (xx < x0 + bw) & (yy >= top) & (yy < min(bottom, h))
                depth[box] = z
                visible = (np.isfinite(depth) & (depth < 60)).astype(np.float32)
                base = np.where(np.isfinite(depth), 1.0 / (1.0 + 0.1 * np.nan_to_num(depth, posinf=1e3)), 0.0)
                for illum in illuminations:
                    if illum == "HB":
                        light = base
                    else:
                        checker = ((xx // 4 + yy // 4) % 2).astype(np.float32)
                        light = base * (0.5 + 0.5 * checker * visible)
                    img = np.stack([light, 0.9 * light, 0.8 * light], -1)
                    img = (255 * np.clip(img + rng.normal(0, 0.01, img.shape), 0, 1)).astype(np.uint8)
                    d = root / illum / split / m
                    write_png(d / IMAGE_DIR / f"{k}.png", img)
                    write_exr(d / DEPTH_DIR / f"{k}.exr", depth)
                    if uv:
                        u = np.where(visible > 0, xx, np.nan).astype(np.float32)
                        v = np.where(visible > 0, yy, np.nan).astype(np.float32)
                        write_exr(d / UV_DIR / f"{k}.exr", {"U": u, "V": v, "visible": visible})
    return root

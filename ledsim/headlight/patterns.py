"""Patterns for the HD module and illumination spec strings.

A *pattern* turns a module into a control matrix in [0, 1] (rows x cols, row 0 at the top).
Patterns are looked up by spec string: a registered name, optionally followed by a number
(``checker0.5`` = checker with 0.5 deg cells) or by ``:ARGUMENT`` (``image:logo.png``).

Cell patterns (checker, hlines, vlines) take a quantisation suffix:

* ``checker0.5`` = ``checker0.5@pixel`` (default): every cell is the same whole number of module
  pixels, n = max(1, round(cell / pitch)) per axis, counted from the optical axis - what an HD
  controller draws. The effective cell is n x pitch (0.530 x 0.500 deg for 0.5 deg on ``nsdd``).
* ``checker0.5@angle``: angle-true edges - each edge on the pixel boundary nearest k x cell, so
  the cells average exactly the angle asked for but are 1 or 2 pixels wide on ``nsdd``.

An *illumination* is what lights one image: ``+``-joined tokens, each an HD-module pattern or a
lamp group, e.g. ``checker0.5``, ``hb`` (high beams alone), ``checker0.5+lb``. As in the paper, a
pattern image is lit by the HD module alone and a high-beam image by the high beams alone.
A ``mask`` token (``checker1.0+mask``, ``checker1.0+mask0.8:car,person``) switches off the pattern's
pixels that would reach a road user, per frame (``antiglare.py``, docs/glare.md).

Adding a pattern in Python::

    from ledsim.headlight import register_pattern

    @register_pattern("dots", doc="dots every N deg")
    def dots(module, spacing_deg):
        h, v = module.pixel_centres()
        return ((np.mod(h, spacing_deg) < module.pitch_h_deg) & (np.mod(v, spacing_deg) < module.pitch_v_deg))
"""
from __future__ import annotations

import re
import warnings
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Callable

import numpy as np

from ..errors import LedsimError
from ..io.images import exr_size, read_exr
from ..spectra import LUMINANCE_WEIGHTS, srgb_decode
from .antiglare import is_mask_token, parse_mask
from .module import MODULE_PRESETS, HDModule

if TYPE_CHECKING:   # antiglare imports this module
    from .antiglare import MaskSpec

PatternFn = Callable[[HDModule, "float | str | None"], np.ndarray]


@dataclass(frozen=True)
class PatternInfo:
    name: str
    fn: PatternFn
    doc: str
    argument: str  # "none", "angle" (a number in degrees) or "text" (after a colon)
    quantised: bool = False  # takes @pixel / @angle: fn(module, size_deg, quantise)


PATTERNS: dict[str, PatternInfo] = {}

# Lamp groups an illumination can switch on, besides the HD module: every rig lamp whose
# name starts with the prefix (high_beam_left, high_beam_right, ...).
LAMP_GROUPS = {"hb": "high_beam", "lb": "low_beam"}
# Every ego lamp off: the frame under its own lights alone, the image each light-groups
# illumination adds its ego lamps to (docs/dataset.md: recomposing inputs).
SCENE_LIGHTS = "scene-lights"


QUANTISATIONS = ("pixel", "angle")
# image: patterns are area-resampled onto a matrix of at most a few thousand pixels per side, and
# a picture is decoded whole as float32 RGB + luminance (16 bytes a pixel): 4096 x 4096 is plenty
MAX_PATTERN_PIXELS = 4096 * 4096
TOO_LARGE = f"more than the {MAX_PATTERN_PIXELS:,} px a pattern image may have; scale it down"


def register_pattern(name: str, *, doc: str = "", argument: str = "none", quantised: bool = False):
    """Decorator: make ``fn(module, argument) -> matrix`` available as spec ``name[ARG]``.

    ``quantised=True`` (angle patterns only): ``fn(module, size_deg, quantise)`` with quantise
    'pixel' or 'angle', chosen by the spec's ``@pixel`` / ``@angle`` suffix."""
    if not re.fullmatch(r"[a-z][a-z_]*", name) or name in LAMP_GROUPS or name.startswith("mask"):
        raise ValueError(f"invalid pattern name {name!r}")

    def wrap(fn: PatternFn) -> PatternFn:
        PATTERNS[name] = PatternInfo(name, fn, doc or ((fn.__doc__ or "").strip().splitlines() or [name])[0], argument,
                                     quantised)
        return fn

    return wrap


def _require_resolvable(module: HDModule, spec: str, size_deg: float, axes: str) -> None:
    """A feature narrower than a pixel cannot be shown: say which preset can."""
    pitches = {"h": module.pitch_h_deg, "v": module.pitch_v_deg}
    worst = max(pitches[a] for a in axes)
    if size_deg < worst - 1e-9:
        finer = [p.name for p in MODULE_PRESETS.values()
                 if max(p.pitch_h_deg, p.pitch_v_deg) <= size_deg + 1e-9]
        hint = f"; use the '{finer[0]}' module preset (--module {finer[0]})" if finer else ""
        raise LedsimError(f"pattern {spec!r}: {size_deg:g} deg is smaller than the pixel pitch of module "
                          f"'{module.name}' ({module.pitch_h_deg:.4g} x {module.pitch_v_deg:.4g} deg){hint}")


def pixels_per_cell(module: HDModule, cell_deg: float, axis: str) -> int:
    """Whole module pixels per cell along 'h' or 'v': round(cell / pitch), at least 1."""
    pitch = module.pitch_h_deg if axis == "h" else module.pitch_v_deg
    return max(1, int(np.floor(cell_deg / pitch + 0.5)))


def cell_index(module: HDModule, cell_deg: float, axis: str, quantise: str) -> np.ndarray:
    """Cell number of every pixel column ('h', left to right) or row ('v', top to bottom); cell 0
    starts at the optical axis (right of it / above it)."""
    if quantise == "angle":
        # Pixel centres sample the ideal pattern, so each cell edge falls on the pixel boundary
        # nearest to its exact angle. The small offset keeps centres that sit exactly on an edge
        # from flickering between runs/platforms.
        h, v = module.pixel_centres()
        angle = h[0] if axis == "h" else v[:, 0]
        return np.floor(angle / cell_deg + 1e-9).astype(np.int64)
    n = pixels_per_cell(module, cell_deg, axis)
    if axis == "h":
        offset = np.arange(module.cols) - module.cols // 2          # 0 = first pixel right of the axis
    else:
        offset = module.rows // 2 - 1 - np.arange(module.rows)      # 0 = first pixel above the axis
    return np.floor_divide(offset, n)


def cell_description(module: HDModule, cell_deg: float, quantise: str) -> str:
    """The cells a spec really draws on ``module``, in pixels and degrees."""
    if quantise == "angle":
        widths = []
        for axis in "hv":
            runs = np.diff(np.flatnonzero(np.diff(cell_index(module, cell_deg, axis, "angle"))))
            widths.append(f"{runs.min()}-{runs.max()}" if runs.size else "-")
        return (f"{cell_deg:g} deg on average, edges on the nearest pixel boundary "
                f"({widths[0]} x {widths[1]} px, angle-true)")
    nh, nv = pixels_per_cell(module, cell_deg, "h"), pixels_per_cell(module, cell_deg, "v")
    return (f"{nh} x {nv} px = {nh * module.pitch_h_deg:.4g} x {nv * module.pitch_v_deg:.4g} deg "
            f"(whole pixels; asked {cell_deg:g} deg)")


@register_pattern("checker", doc="checkerboard with square cells of N deg, a corner on the optical axis",
                  argument="angle", quantised=True)
def checker(module: HDModule, cell_deg: float, quantise: str = "pixel") -> np.ndarray:
    _require_resolvable(module, f"checker{cell_deg:g}", cell_deg, "hv")
    ih, iv = cell_index(module, cell_deg, "h", quantise), cell_index(module, cell_deg, "v", quantise)
    return ((ih[None, :] + iv[:, None]) % 2 == 0).astype(np.float32)


@register_pattern("hlines", doc="horizontal lines: bands N deg high, alternately on and off",
                  argument="angle", quantised=True)
def hlines(module: HDModule, width_deg: float, quantise: str = "pixel") -> np.ndarray:
    _require_resolvable(module, f"hlines{width_deg:g}", width_deg, "v")
    iv = cell_index(module, width_deg, "v", quantise)
    return np.broadcast_to((iv[:, None] % 2 == 0), module.shape).astype(np.float32)


@register_pattern("vlines", doc="vertical lines: bands N deg wide, alternately on and off",
                  argument="angle", quantised=True)
def vlines(module: HDModule, width_deg: float, quantise: str = "pixel") -> np.ndarray:
    _require_resolvable(module, f"vlines{width_deg:g}", width_deg, "h")
    ih = cell_index(module, width_deg, "h", quantise)
    return np.broadcast_to((ih[None, :] % 2 == 0), module.shape).astype(np.float32)


@register_pattern("full", doc="every pixel on (the module's full-on distribution)")
def full(module: HDModule, _arg=None) -> np.ndarray:
    return np.ones(module.shape, np.float32)


@register_pattern("image", doc="any picture (PNG/JPEG/EXR), its luminance area-resampled onto the matrix", argument="text")
def image(module: HDModule, path: str) -> np.ndarray:
    from PIL import Image

    p = Path(path)
    try:
        if p.suffix.lower() == ".exr":
            _refuse_large(*exr_size(p))
            chans = read_exr(p)
            lum = chans["Y"] if "Y" in chans else sum(float(w) * chans[c] for w, c in zip(LUMINANCE_WEIGHTS, "RGB"))
            pil = Image.fromarray(np.clip(lum, 0, 1).astype(np.float32), mode="F")
        else:
            with _opened_image(p) as im:
                im.load()
                # sRGB-encoded picture -> linear luminance, so grey levels mean intensity fractions
                rgb = np.asarray(im.convert("RGB"), np.float32) / 255.0
            pil = Image.fromarray((srgb_decode(rgb) @ LUMINANCE_WEIGHTS.astype(np.float32)), mode="F")
    except (OSError, ValueError) as exc:
        raise LedsimError(f"cannot read pattern image ({exc})", source=str(path)) from None
    resized = pil.resize((module.cols, module.rows), Image.Resampling.BOX)
    return np.clip(np.asarray(resized, np.float32), 0.0, 1.0)


def _opened_image(path: Path):
    """The picture, opened (PIL reads only its header here) and refused when it declares more
    than MAX_PATTERN_PIXELS, before a byte of it is decoded."""
    from PIL import Image

    with warnings.catch_warnings():
        warnings.simplefilter("error", Image.DecompressionBombWarning)
        try:
            im = Image.open(path)
        except (Image.DecompressionBombError, Image.DecompressionBombWarning):
            raise ValueError(f"it declares {TOO_LARGE}") from None
    if im.width * im.height > MAX_PATTERN_PIXELS:
        im.close()
        _refuse_large(im.width, im.height)
    return im


def _refuse_large(width: int, height: int) -> None:
    if width * height > MAX_PATTERN_PIXELS:
        raise ValueError(f"{width} x {height} px is {TOO_LARGE}")


def pattern_names() -> str:
    return ", ".join(f"{n}N[@pixel|@angle]" if i.quantised else f"{n}N" if i.argument == "angle"
                     else f"{n}:ARG" if i.argument == "text" else n for n, i in PATTERNS.items())


@dataclass(frozen=True)
class PatternSpec:
    """A parsed pattern spec: the registered pattern, its argument and quantisation."""
    info: PatternInfo
    arg: "float | str | None"
    quantise: str | None   # 'pixel' / 'angle' for quantised patterns, else None


def parse_pattern(spec: str) -> PatternSpec:
    """Split ``name[N][@pixel|@angle]`` or ``name:TEXT``; LedsimError naming the problem."""
    name, _, text = spec.partition(":")
    m = re.fullmatch(r"([a-z_]+)([0-9]*\.?[0-9]*)(?:@([a-z]*))?", name)
    info = PATTERNS.get(m.group(1)) if m else None
    if info is None:
        raise LedsimError(f"unknown pattern {spec!r} (known: {pattern_names()}, plus lamp groups "
                          f"{', '.join(LAMP_GROUPS)})")
    number, quantise = m.group(2), m.group(3)
    if quantise is not None and not info.quantised:
        raise LedsimError(f"pattern {spec!r}: only cell patterns take @pixel / @angle")
    if quantise is not None and quantise not in QUANTISATIONS:
        raise LedsimError(f"pattern {spec!r}: unknown quantisation @{quantise} (use @pixel or @angle)")
    if info.argument == "angle":
        try:
            arg = float(number)
        except ValueError:
            raise LedsimError(f"pattern {spec!r} needs a size in degrees, e.g. {info.name}0.5") from None
        if not (arg > 0 and np.isfinite(arg)) or text:
            raise LedsimError(f"pattern {spec!r}: size must be a positive number of degrees")
    elif info.argument == "text":
        if number or not text:
            raise LedsimError(f"pattern {spec!r} needs an argument, e.g. {info.name}:PATH")
        arg = text
    else:
        if number or text:
            raise LedsimError(f"pattern {spec!r} takes no argument")
        arg = None
    return PatternSpec(info, arg, (quantise or "pixel") if info.quantised else None)


def pattern_matrix(spec: str, module: HDModule) -> np.ndarray:
    """Control matrix (rows x cols, values in [0, 1]) of one pattern spec on ``module``."""
    p = parse_pattern(spec)
    raw = p.info.fn(module, p.arg, p.quantise) if p.info.quantised else p.info.fn(module, p.arg)
    matrix = np.asarray(raw, dtype=np.float32)
    if matrix.shape != module.shape:
        raise LedsimError(f"pattern {spec!r} returned shape {matrix.shape}, module is {module.shape}")
    return np.clip(matrix, 0.0, 1.0)


def pattern_cells(spec: str, module: HDModule) -> str | None:
    """What cells ``spec`` draws on ``module`` (None for patterns without cells)."""
    p = parse_pattern(spec)
    return cell_description(module, p.arg, p.quantise) if p.info.quantised else None


@dataclass(frozen=True)
class Illumination:
    """What lights one image: an optional HD-module pattern plus lamp groups."""

    spec: str                    # as the user wrote it, e.g. "checker0.5+lb"
    pattern: str | None          # HD-module pattern spec, or None when the module is off
    lamps: tuple[str, ...]       # lamp-name prefixes switched on besides the HD module
    mask: "MaskSpec | None" = None   # anti-glare mask of the pattern (antiglare.py), per frame

    @property
    def name(self) -> str:
        """A file-system friendly name (used as the output sub-folder)."""
        return re.sub(r"[^A-Za-z0-9._+-]", "_", self.spec)


def parse_illumination(spec: str) -> Illumination:
    if spec == SCENE_LIGHTS:
        return Illumination(spec, None, ())
    tokens = [t.strip() for t in spec.split("+")] if spec else []
    if not tokens or any(not t for t in tokens):
        raise LedsimError(f"empty illumination spec {spec!r} (e.g. checker0.5, hb, checker0.5+lb)")
    pattern, lamps, mask = None, [], None
    for tok in tokens:
        if is_mask_token(tok):
            if mask is not None:
                raise LedsimError(f"illumination {spec!r} has two masks")
            mask = parse_mask(tok)
            continue
        if tok in LAMP_GROUPS:
            lamps.append(LAMP_GROUPS[tok])
            continue
        name = re.match(r"[a-z_]*", tok).group(0)
        if tok == SCENE_LIGHTS:
            raise LedsimError(f"illumination {spec!r}: {SCENE_LIGHTS} (every ego lamp off) stands alone")
        if name not in PATTERNS:
            raise LedsimError(f"unknown pattern {tok!r} in {spec!r} (known: {pattern_names()}, "
                              f"plus lamp groups {', '.join(LAMP_GROUPS)})")
        if pattern is not None:
            raise LedsimError(f"illumination {spec!r} has two HD-module patterns; the module shows one at a time")
        pattern = tok
    if mask is not None and pattern is None:
        raise LedsimError(f"illumination {spec!r}: a mask switches off HD-module pixels, so it needs a pattern "
                          f"(e.g. checker1.0+mask)")
    return Illumination(spec, pattern, tuple(dict.fromkeys(lamps)), mask)

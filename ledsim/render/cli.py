"""`ledsim render SCENE.xml --illumination checker0.5 --illumination hb --out DIR`."""
from __future__ import annotations

import argparse
import math
import sys
import time
from pathlib import Path

from ..cli_base import add_quiet, lamp_file
from ..errors import LedsimError
from ..headlight import Illumination, module_preset, parse_illumination
from ..rig import Rig
from ..sampling import DEFAULT_SAMPLER, SAMPLERS
from ..signals import sigterm_as_interrupt
from .exposure import AUTO_PERCENTILE, parse_exposure
from .limits import check_frame_size, check_render_samples
from .out_folder import check_out, in_staging
from .render_folder import render_into_folder
from .renderer import RenderSettings, SceneRenderer
from .settings import check_illumination
from .window import Window

EPILOG = """\
examples:
  ledsim render scenes/demo_street.xml --pattern checker0.5 --pattern hb --out out/demo
  ledsim render scenes/wall.xml -D distance=20 --pattern checker0.5 --spp 16 --out out/wall20
  ledsim render scenes/flat_road.xml --pattern checker0.5+lb --rig prototype --out out/road
  ledsim render my_scene.xml --photometry low_beam_left=measured.ldt --pattern lb --out out/mine
  ledsim render scenes/demo_street.xml --window 640:320 --out out/win   # only the trainer's 320x320 crop
  ledsim render scenes/demo_street.xml --module dmd -p checker0.5 -p checker0.25 -p checker0.125 -p hb \
      --relight --out out/study   # the module's light traced once, every pattern composed from it

illuminations (--illumination or its old name --pattern, -p; repeatable; '+' combines):
  checkerN  hlinesN  vlinesN   HD-module patterns, N = cell / band size in degrees
  full                         every HD-module pixel on
  image:PATH                   a picture resampled onto the matrix
  hb / lb                      the high beams / the low beams (both sides)
  e.g. checker0.5+lb           pattern over low beams
  A pattern image is lit by the HD module alone and a high-beam image by the high beams alone.

outputs in DIR:
  distance_to_image_plane.exr (z-depth, m, channel Y, inf = sky), distance_to_camera.exr,
  normals.exr (camera frame), instance_segmentation.png (16-bit), semantic_segmentation.png,
  headlight_uv.exr (HD-module pixel per camera pixel + visibility), camera_params.json,
  preview.png, and per illumination <name>/hdr_color.exr (cd/m^2), <name>/ldr_color.png and
  <name>/glare.json (intensity and illuminance at other road users' eyes, docs/glare.md).
  checker1.0+mask: the pattern with the pixels that would reach a road user switched off.
"""


def _key_value(text: str) -> tuple[str, str]:
    key, sep, value = text.partition("=")
    if not sep or not key:
        raise argparse.ArgumentTypeError(f"expected NAME=VALUE, got {text!r}")
    return key, value


def register(sub) -> None:
    p = sub.add_parser("render", help="render a Mitsuba scene under the HD headlight, with ground truth",
                       description="Render a Mitsuba 3 XML scene lit by the ego rig's lamps, in physical units "
                                   "(1 = 1 cd/m^2), plus exact ground truth. The scene is loaded once and "
                                   "rendered under each illumination.",
                       epilog=EPILOG, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("scene", help="Mitsuba 3 XML scene (its <sensor>, if any, places the ego camera)")
    p.add_argument("--illumination", "--pattern", "-p", action="append", dest="patterns", metavar="SPEC",
                   help="illumination spec to render: an HD pattern, lamps, or both joined by '+' (repeatable; "
                        "default: checker0.5 and hb; --pattern is the old name)")
    p.add_argument("--out", "-o", required=True,
                   help="output folder, written whole and atomically; a non-empty one needs --overwrite")
    p.add_argument("--overwrite", action="store_true",
                   help="replace an existing --out that is an earlier ledsim render (whole and atomically: never a "
                        "mix of two renders); any other folder is refused")
    p.add_argument("--rig", default=None, help="rig TOML file or preset (nsdd, prototype); see 'ledsim rig show'")
    p.add_argument("--photometry", action="append", type=lamp_file, default=[], metavar="LAMP=FILE",
                   help="replace a lamp's IES/LDT file (lamps: hd_module, low_beam_left, ...; 'ledsim rig show' "
                        "lists them); repeatable")
    p.add_argument("--module", default=None, help="HD module preset: nsdd (132x28, 35x7 deg) or dmd (14x7 deg)")
    p.add_argument("--spp", type=int, default=16, help="samples per pixel of the scene lights and of a one-pass "
                   "render (default 16; rounded to what --sampler takes)")
    p.add_argument("--sampler", default=DEFAULT_SAMPLER, choices=SAMPLERS,
                   help=f"pixel sampler (default {DEFAULT_SAMPLER}; spp rounds to what it takes: multijitter a*b, "
                        "ldsampler powers of 4)")
    p.add_argument("--ego-spp", type=int, default=None, metavar="N",
                   help="samples per pixel per lit ego lamp (default: --spp / 4): one trace renders every "
                        "illumination's lamps at N x the most lamps one illumination lights (the high beam: 2N), "
                        "each lamp evaluated at every path vertex; the scene's own lights are rendered once at "
                        "--spp and shared by every illumination")
    p.add_argument("--no-light-groups", action="store_true",
                   help="render every light in one pass per illumination (no shared scene-lights image)")
    p.add_argument("--denoise", choices=("none", "scene-lights"), default="none",
                   help="scene-lights: denoise the scene's own lights (street lights, ambient fill) with Intel "
                        "Open Image Denoise; the ego lamps and the pattern stay raw (default none)")
    p.add_argument("--relight", action="store_true",
                   help="trace the HD module's light once and compose every pattern from it (exact, same noise as "
                        "a true render; the high beam stays a true render; docs/render.md, Relighting)")
    p.add_argument("--seed", type=int, default=0, help="sampler seed; same seed, same bytes (default 0)")
    p.add_argument("--width", type=int, default=None, help="image width (default: the rig's, 1920)")
    p.add_argument("--height", type=int, default=None, help="image height (default: the rig's, 1080)")
    p.add_argument("--window", default=None, metavar="CROP:SIZE",
                   help="render only the centred CROP square of the frame at SIZE pixels, e.g. 640:320 "
                        "(the paper's crop and resize; HxW:HxW for rectangles)")
    p.add_argument("--max-depth", type=int, default=3, help="path length: 2 = direct light only (default 3)")
    p.add_argument("--ambient-lux", type=float, default=0.5,
                   help="uniform sky giving this horizontal illuminance, lux (default 0.5; skipped "
                        "if the scene has its own environment)")
    p.add_argument("--variant", default=None, help="Mitsuba variant (default: cuda_ad_rgb > llvm_ad_rgb > scalar_rgb)")
    p.add_argument("-D", dest="defines", action="append", type=_key_value, default=[], metavar="NAME=VALUE",
                   help="set a <default> parameter of the XML scene, e.g. -D distance=20")
    _add_exposure_option(p)
    p.add_argument("--no-preview", action="store_true", help="skip preview.png")
    add_quiet(p, "print only errors")
    p.set_defaults(func=run)


def _add_exposure_option(p) -> None:
    p.add_argument("--exposure", default="auto", metavar="auto|CD_M2",
                   help="luminance (cd/m^2) that maps to white in ldr_color.png and preview.png; auto (default): "
                        f"per illumination, the {AUTO_PERCENTILE:g}th percentile of the luminance in the HD "
                        "module's field (camera_params.json 'exposure' says each); datasets keep the rig's fixed "
                        "exposure_white_cd_m2")


def named_lamp_files(values) -> dict[str, str]:
    """lamp -> file of ``--photometry`` values (:func:`~ledsim.cli_base.lamp_file`'s pairs): each
    must name its lamp, a render has several."""
    for lamp, file in values:
        if lamp is None:
            raise LedsimError(f"--photometry {file!r}: name the lamp, LAMP=FILE (e.g. hd_module={file}; "
                              f"'ledsim rig show' lists the rig's lamps)")
    return dict(values)


def _settings_from_args(args):
    return render_setup(args.patterns or ["checker0.5", "hb"], rig=args.rig, photometry=named_lamp_files(args.photometry),
                        module=args.module, spp=args.spp, seed=args.seed, width=args.width, height=args.height,
                        window=args.window, max_depth=args.max_depth, ambient_lux=args.ambient_lux,
                        variant=args.variant, sampler=args.sampler, light_groups=not args.no_light_groups,
                        ego_spp=args.ego_spp, denoise=args.denoise, relight=args.relight)


def render_setup(specs, *, rig=None, photometry=None, module=None, spp=16, seed=0, width=None, height=None,
                 window=None, max_depth=3, ambient_lux=0.5, variant=None, sampler=None, light_groups=True,
                 ego_spp=None, denoise="none", relight=False):
    """(rig, RenderSettings, illuminations) of ``ledsim render``'s options, every one checked
    before anything is loaded (LedsimError naming the bad one). ``specs``: illumination strings
    (or Illumination objects); ``rig``: a Rig, a TOML file or a preset name; ``window``: "CROP:SIZE"
    or a Window. Shared by the CLI and ``ledsim.api``."""
    illuminations = [s if isinstance(s, Illumination) else parse_illumination(s) for s in specs]
    if not illuminations:
        raise LedsimError("no illumination to render (give at least one, e.g. 'checker0.5' or 'hb')")
    names = [i.name for i in illuminations]
    if len(set(names)) != len(names):
        raise LedsimError(f"the same illumination is requested twice: {', '.join(i.spec for i in illuminations)}")
    _check_numbers(spp=spp, seed=seed, width=width, height=height, max_depth=max_depth, ego_spp=ego_spp,
                   ambient_lux=ambient_lux)
    photometry = dict(photometry or {})
    rig = (rig if isinstance(rig, Rig) else Rig.load(rig)).with_photometry(photometry)
    changes = {k: v for k, v in (("width", width), ("height", height)) if v}
    if changes:
        rig = rig.with_camera(**changes)
    if module:   # a --photometry hd_module=FILE given too stays the module's file
        kept = rig.hd_module.photometry if photometry.get("hd_module") else None
        rig = rig.with_module(module_preset(module), kept)
    for ill in illuminations:
        check_illumination(rig, ill)
    check_frame_size(rig.camera.width, rig.camera.height, spp)
    if isinstance(window, str):
        window = Window.make(*Window.parse(window), rig.camera.width, rig.camera.height)
    elif window is not None and not isinstance(window, Window):
        raise LedsimError(f"--window must be CROP:SIZE (e.g. 640:160) or a Window, got {window!r}")
    settings = RenderSettings(spp=spp, seed=seed, max_depth=max_depth, ambient_lux=ambient_lux, variant=variant,
                              window=window, sampler=sampler or DEFAULT_SAMPLER, light_groups=light_groups,
                              ego_spp=ego_spp, denoise=denoise, relight=relight)
    check_render_samples(settings, rig, illuminations)
    return rig, settings, illuminations


def _check_numbers(*, ambient_lux, seed, **counts) -> None:
    """Whole counts >= 1 (None: the default), a whole seed and a real illuminance >= 0; from Python
    these arrive without argparse's type conversion."""
    for name, value in counts.items():
        what = "--" + name.replace("_", "-")
        if value is None:
            continue
        if isinstance(value, bool) or not isinstance(value, int):
            raise LedsimError(f"{what} must be a whole number, got {value!r}")
        if value < 1:
            raise LedsimError(f"{what} must be at least 1, got {value}")
    if isinstance(seed, bool) or not isinstance(seed, int):
        raise LedsimError(f"--seed must be a whole number, got {seed!r}")
    if isinstance(ambient_lux, bool) or not isinstance(ambient_lux, (int, float)) or not 0 <= ambient_lux < math.inf:
        raise LedsimError(f"--ambient-lux must be a finite number >= 0, got {ambient_lux!r}")


def render_to_folder(scene, out, rig, settings, illuminations, *, defines=None, preview=True, overwrite=False,
                     log=print, exposure=None):
    """Render everything into a staging folder beside ``out``, then put it in place of ``out`` whole;
    returns the :class:`~ledsim.render.record.RenderRecord`. ``exposure``: an
    :class:`~ledsim.render.exposure.Exposure` (default: the rig's fixed white point)."""
    out = check_out(out, overwrite)   # before loading anything
    t0 = time.perf_counter()
    renderer = SceneRenderer(scene, rig, settings, scene_params=dict(defines or {}))

    def write_into(staging):
        _log_start(log, scene, renderer)
        return render_into_folder(renderer, illuminations, staging, preview=preview, exposure=exposure, log=log)

    record = in_staging(out, overwrite, write_into)
    log(f"  ground truth {record.stats.ground_truth_s:.2f} s, total {time.perf_counter() - t0:.1f} s -> {out}")
    return record


def _log_start(log, scene, renderer) -> None:
    cam, settings = renderer.rig.camera, renderer.settings
    win = settings.window
    size = f"{cam.width}x{cam.height}" + (f" window {win.width}x{win.height}" if win else "")
    ego = f"{settings.ego_spp_per_lamp} spp per ego lamp" + (" (one trace for all)" if renderer.joint_ego else "")
    spp = f"{settings.scene_spp} spp scene lights + {ego}" if settings.light_groups else f"{settings.scene_spp} spp"
    name = Path(scene).name if isinstance(scene, (str, Path)) else renderer.loaded.source
    log(f"ledsim: {name}: {size}, {spp} ({settings.sampler}), variant "
        f"{renderer.variant} ({renderer.variant_reason}), HD module '{renderer.module.name}'")


def run(args) -> int:
    check_out(Path(args.out), args.overwrite)   # before loading anything
    rig, settings, illuminations = _settings_from_args(args)
    exposure = parse_exposure(args.exposure)
    log = (lambda *a, **k: None) if args.quiet else (lambda *a, **k: print(*a, **k, file=sys.stderr))
    with sigterm_as_interrupt():   # kill / a scheduler's stop: staging removed, as for Ctrl-C
        render_to_folder(args.scene, args.out, rig, settings, illuminations, defines=args.defines,
                         preview=not args.no_preview, overwrite=args.overwrite, log=log, exposure=exposure)
    return 0

"""`ledsim headlight show|info`: look at what the HD module emits."""
from __future__ import annotations

import argparse
import dataclasses
import json
import math
import sys
from pathlib import Path

from ..cli_base import lamp_file
from ..errors import LedsimError
from ..io import ensure_writable_dir
from ..io.atomic import atomic_path
from ..photometry import load_photometry
from ..rig import HD_MODULE, Rig
from ..scenes.annotations import box_corners
from ..spectra import lamp_rgb, luminance
from . import LensModel, module_preset, pattern_matrix
from .antiglare import DEFAULT_MARGIN_DEG, apply_mask, mask_matrix
from .contrast import region_contrast
from .emission import HeadlightEmission
from .patterns import pattern_cells
from .projection_rules import DEFAULT_MIN_DEPRESSION_DEG, check_projection
from .show import draw, draw_colour_fringes

EPILOG = """\
examples:
  ledsim headlight show --pattern checker0.5 --out checker.png
  ledsim headlight show --module dmd --pattern checker0.125 --out dmd.png
  ledsim headlight show --pattern image:logo.png --lens ideal --out logo.png
  ledsim headlight info --pattern checker0.5
  ledsim headlight info --pattern checker0.5@angle    # angle-true cell edges (1-2 px cells)
  ledsim headlight check checker1.0                   # pixels breaking the road-projection rules
  ledsim headlight show --pattern checker1.0 --mask-box 50,3.5,-0.675,4.5,1.8,1.45 --out masked.png

cell patterns (checkerN, hlinesN, vlinesN) draw whole-pixel cells by default (N rounded to a whole
number of module pixels, @pixel); @angle puts every edge on the pixel boundary nearest k x N deg.
"""


def _common(p):
    p.add_argument("--pattern", "-p", default="checker0.5", metavar="SPEC",
                   help="HD-module pattern spec: the pattern part of 'ledsim render --illumination', no lamps "
                        "(default checker0.5)")
    p.add_argument("--module", default="nsdd", help="module preset: nsdd (132x28, 35x7 deg) or dmd (14x7 deg)")
    p.add_argument("--photometry", type=lamp_file, default=None, metavar="LAMP=FILE",
                   help=f"the HD module's base IES/LDT file, as in 'ledsim render': {HD_MODULE}=FILE, or FILE alone "
                        "(the module is the one lamp here; default: the preset's)")
    p.add_argument("--lens", default=None, choices=["led_matrix", "dmd", "ideal"],
                   help="lens preset (default: the module's; 'ideal' = no aberrations)")


def register(sub) -> None:
    p = sub.add_parser("headlight", help="draw / describe the HD module's emitted intensity",
                       description="Inspect the HD matrix headlight: control matrix, lens, intensity in cd.",
                       epilog=EPILOG, formatter_class=argparse.RawDescriptionHelpFormatter)
    hs = p.add_subparsers(dest="headlight_command", metavar="ACTION")
    show = hs.add_parser("show", help="PNG of the control matrix and emitted intensity (like the paper's Fig. 4)",
                         epilog=EPILOG, formatter_class=argparse.RawDescriptionHelpFormatter)
    _common(show)
    show.add_argument("--out", "-o", default="headlight.png", help="output PNG (default headlight.png)")
    show.add_argument("--fringes", default=None, metavar="PNG", help="also draw a true-colour zoom on the field edge")
    show.add_argument("--mask-box", action="append", default=[], metavar="X,Y,Z,L,W,H",
                      help="draw the anti-glare masked matrix for a road-user box: centre X,Y,Z (m from the "
                           "camera, x forward, y left, z up) and size L,W,H (m), on the rig's HD lamp pose "
                           "(repeatable; docs/glare.md)")
    show.add_argument("--mask-margin", type=float, default=None, metavar="DEG",
                      help="grow each box by this angle (default: the mask's, 0.6 deg)")
    show.add_argument("--rig", default=None, help="rig TOML or preset giving the HD lamp's pose (default nsdd)")
    show.set_defaults(func=_show)
    check = hs.add_parser("check", help="which pixels of a pattern break the road-projection rules (docs/glare.md)",
                          description="Report, for a pattern on the rig's HD module, what the rules for road "
                                      "projections allow and which module pixels break them. Exit 1 if any do.")
    check.add_argument("pattern_spec", metavar="SPEC", help="HD-module pattern spec (as --pattern), e.g. checker0.5")
    check.add_argument("--module", default=None, help="module preset (default: the rig's)")
    check.add_argument("--rig", default=None, help="rig TOML or preset (default nsdd)")
    check.add_argument("--min-depression-deg", type=float, default=None, metavar="DEG",
                       help="lit pixels must point at least this far below the horizon (default 0.57, "
                            "ledsim's assumption)")
    check.add_argument("--json", action="store_true", help="print the report as JSON")
    check.set_defaults(func=_check)
    info = hs.add_parser("info", help="print the module, lens and intensity statistics")
    _common(info)
    info.set_defaults(func=_info)
    p.set_defaults(func=lambda a: p.print_help() or 2)


def module_photometry(value) -> str | None:
    """The file of a ``--photometry`` value (:func:`~ledsim.cli_base.lamp_file`'s pair, or None) for
    the HD module, the one lamp this command draws."""
    if value is None:
        return None
    lamp, file = value
    if lamp not in (None, HD_MODULE):
        raise LedsimError(f"--photometry {lamp}=...: 'ledsim headlight' draws the HD module alone; give "
                          f"{HD_MODULE}=FILE or FILE")
    return file


def build(args):
    module = module_preset(args.module)
    if args.lens:
        module = dataclasses.replace(module, lens=LensModel.preset(args.lens))
    base = load_photometry(module_photometry(args.photometry) or module.base_photometry)
    control = pattern_matrix(args.pattern, module)
    return HeadlightEmission(module, control, base, lamp_rgb())


def _show(args) -> int:
    emission = build(args)
    mask_note = ""
    if args.mask_box:
        emission, mask_note = _masked(emission, args)
    ensure_writable_dir(Path(args.out).resolve().parent)
    cells = pattern_cells(args.pattern, emission.module)
    with atomic_path(args.out) as tmp:
        draw(emission, tmp, (f"{args.pattern}, cells {cells}" if cells else args.pattern) + mask_note)
    if args.fringes:
        with atomic_path(args.fringes) as tmp:
            draw_colour_fringes(emission, tmp)
    print(f"wrote {args.out}", file=sys.stderr)
    return 0


def _masked(emission, args):
    """The emission with the pixels reaching the --mask-box boxes switched off, and a title note."""
    rig = Rig.load(args.rig)
    cam = rig.default_camera_to_world()
    boxes = []
    for text in args.mask_box:
        try:
            x, y, z, l, w, h = (float(t) for t in text.split(","))
        except ValueError:
            raise LedsimError(f"--mask-box {text!r}: expected X,Y,Z,L,W,H in metres") from None
        if not all(math.isfinite(v) for v in (x, y, z, l, w, h)):
            raise LedsimError(f"--mask-box {text!r}: every value must be a finite number of metres")
        if min(l, w, h) <= 0:
            raise LedsimError(f"--mask-box {text!r}: the size L,W,H must be positive")
        centre = cam[:3, :3] @ [y, z, x] + cam[:3, 3]     # vehicle axes -> Mitsuba camera axes -> world
        boxes.append(box_corners({"center": centre, "size": (l, w, h), "yaw": 0.0}))
    margin = DEFAULT_MARGIN_DEG if args.mask_margin is None else args.mask_margin
    if not 0 <= margin <= 30:
        raise LedsimError(f"--mask-margin must be 0-30 deg, got {margin:g}")
    lamp_to_world = rig.lamp_to_world(rig.hd_module, cam)
    mask = mask_matrix(emission.module, lamp_to_world, boxes, margin)
    masked = HeadlightEmission(emission.module, apply_mask(emission.control, mask), emission.base, emission.rgb)
    return masked, f" + mask: {int(mask.sum())} px off (margin {margin:g} deg)"


def _check(args) -> int:
    rig = Rig.load(args.rig)
    args.pattern, args.photometry, args.lens = args.pattern_spec, None, None
    args.module = args.module or rig.hd_module.preset or "nsdd"
    dep = DEFAULT_MIN_DEPRESSION_DEG if args.min_depression_deg is None else args.min_depression_deg
    if not 0 <= dep < 90:
        raise LedsimError(f"--min-depression-deg must be 0-90, got {dep:g}")
    report = check_projection(build(args), rig, dep)
    if args.json:
        print(json.dumps(report, indent=2))
        return 0 if report["passed"] else 1
    print(f"pattern     {args.pattern} on module '{report['module']}', lamp pitch {report['lamp_pitch_deg']:+g} deg, "
          f"yaw {report['lamp_yaw_deg']:+g} deg, mounted {report['mounting_height_m']:.2f} m above the road")
    lo, hi = report["field_v_deg"]
    print(f"field       pixel centres from {lo:+.2f} to {hi:+.2f} deg elevation (level vehicle axes)")
    for name, r in report["rules"].items():
        state = "pass" if r["pixels"] == 0 else f"FAIL: {r['pixels']} px, rows {r['rows'][0]}-{r['rows'][1]}, " \
                                                 f"cols {r['cols'][0]}-{r['cols'][1]}"
        print(f"{name:<11} {r['rule']}\n            {state}")
        if r["worst"]:
            w = r["worst"]
            print(f"            worst: row {w['row']} col {w['col']}, {w['intensity_cd']:,.0f} cd at "
                  f"H {w['vehicle_h_deg']:+.2f} V {w['vehicle_v_deg']:+.2f} deg")
        if name == "B50L":
            print(f"            {r['intensity_cd']:,.0f} cd toward B50L, "
                  + ("in pixel" if r["in_field"] else "outside the field, nearest pixel")
                  + f" row {r['pixel'][0]} col {r['pixel'][1]}")
    print("sources and assumptions: docs/glare.md")
    return 0 if report["passed"] else 1


def _info(args) -> int:
    e = build(args)
    m = e.module
    _, _, rgb = e.angular_image()
    cd = luminance(rgb, "float64")
    print(f"module      {m.name}: {m.cols} x {m.rows} px over {m.fov_h_deg:g} x {m.fov_v_deg:g} deg "
          f"(pitch {m.pitch_h_deg:.4g} x {m.pitch_v_deg:.4g} deg)")
    print(f"base        {m.base_photometry}")
    l = m.lens
    print(f"lens        blur sigma {l.blur_sigma0_deg:g} deg + {l.blur_k_per_deg:g}*theta^2, lateral colour "
          f"{l.lateral_colour_per_nm:g}/nm, distortion k1 {l.distortion_k1:g}, "
          f"contrast floor {l.contrast_floor:g} (relative to full-on = the base file)")
    print(f"pattern     {args.pattern}: {float(e.control.mean()) * 100:.1f} % of pixels on")
    cells = pattern_cells(args.pattern, m)
    if cells:
        c = region_contrast(e)
        print(f"cells       {cells}")
        print(f"contrast    Michelson, worst cell after the lens: {c['centre']:.2f} at the centre, "
              f"{c['edges']:.2f} at the field edges")
    print(f"peak        {cd.max():,.0f} cd")
    return 0

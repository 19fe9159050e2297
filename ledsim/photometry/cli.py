"""``ledsim photometry info FILE [--check]``: what a photometry file contains."""
from __future__ import annotations

import argparse
import json

from . import load_photometry
from .regulation import check_beam

EPILOG = """\
examples:
  ledsim photometry info photometry/hd_module_base.ies
  ledsim photometry info photometry/high_beam_r112.ies --check
  ledsim photometry info photometry/low_beam_r112.ies --check --beam low
  ledsim photometry info photometry/street_light.ldt --json

angles: type A (automotive) H > 0 to the right, V > 0 up, in degrees, as seen from
behind the lamp.  --check evaluates the UN R112 class B points (right-hand traffic):
the driving-beam table for --beam high, the passing-beam table for --beam low, and
--beam auto (default) picks by shape (a dark region above the horizon = passing beam).
Exit status: 0 ok, 1 a regulation point fails, 2 unreadable or malformed file.
"""


def register(subparsers) -> None:
    p = subparsers.add_parser(
        "photometry", help="inspect IES LM-63 / EULUMDAT photometry files",
        description="Inspect IES LM-63 (.ies) and EULUMDAT (.ldt) photometry files.",
        epilog=EPILOG, formatter_class=argparse.RawDescriptionHelpFormatter)
    sub = p.add_subparsers(dest="photometry_command", metavar="ACTION")
    info = sub.add_parser(
        "info", help="peak, flux, beam extents, type, sha256; --check for UN R112 points",
        description="Print the peak intensity (cd, H/V), the total flux (lm, integrated over the "
                    "sphere), beam extents (H and V ranges where I >= 10 % and 1 % of Imax), "
                    "photometric type, absolute/relative photometry and the file's sha256.",
        epilog=EPILOG, formatter_class=argparse.RawDescriptionHelpFormatter)
    info.add_argument("file", metavar="FILE", help="an .ies or .ldt file")
    info.add_argument("--check", action="store_true",
                      help="also print the UN R112 regulation table; exit 1 if a point fails")
    info.add_argument("--beam", choices=["high", "low", "auto"], default="auto",
                      help="which table --check uses: high (driving), low (passing) or auto (default)")
    info.add_argument("--json", action="store_true", help="print the summary as JSON instead of text")
    info.set_defaults(func=_info)
    p.set_defaults(func=lambda args: (p.print_help(), 2)[1])


def _fmt_range(ext) -> str:
    if ext is None:
        return "none"
    h0, h1, v0, v1 = ext
    return f"H {h0:+.2f} .. {h1:+.2f} deg, V {v0:+.2f} .. {v1:+.2f} deg"


def _info(args) -> int:
    p = load_photometry(args.file)
    s = p.summary()
    ext10, ext1 = p.beam_extent(0.10), p.beam_extent(0.01)
    beam, rows = check_beam(p, args.beam) if args.check else (None, [])
    failed = [r for r in rows if not r.passed]
    if args.json:
        s["extent_10pct_deg"] = ext10
        s["extent_1pct_deg"] = ext1
        if args.check:
            s["beam"] = beam
            s["check"] = [dict(point=r.point, h_deg=r.h_deg, v_deg=r.v_deg, measured=round(r.measured, 4),
                               unit=r.unit, limit=r.limit, passed=r.passed) for r in rows]
        print(json.dumps(s, indent=2))
        return 1 if failed else 0
    print(f"file        {p.path}")
    print(f"format      {p.format}, type {p.photometric_type}, symmetry {p.symmetry}, "
          f"{'absolute' if p.absolute else 'relative'} photometry")
    print(f"peak        {p.peak_cd:,.0f} cd at H {p.peak_hv[0]:+.2f}, V {p.peak_hv[1]:+.2f} deg")
    print(f"flux        {p.flux_lm:,.1f} lm")
    print(f"I >= 10 %   {_fmt_range(ext10)}")
    print(f"I >= 1 %    {_fmt_range(ext1)}")
    print(f"sha256      {p.sha256}")
    if args.check:
        title = {"high": "driving beam", "low": "passing beam"}[beam]
        print(f"\nUN R112 class B {title} (right-hand traffic){' [auto]' if args.beam == 'auto' else ''}")
        print(f"  {'point':<13}{'H':>7}{'V':>7}{'measured':>12}  {'limit':<30}result")
        for r in rows:
            h = "" if r.h_deg is None else f"{r.h_deg:+.2f}"
            v = "" if r.v_deg is None else f"{r.v_deg:+.2f}"
            m = {"": f"{r.measured:.3f}", "deg": f"{r.measured:+.2f} deg"}.get(r.unit, f"{r.measured:,.0f} cd")
            print(f"  {r.point:<13}{h:>7}{v:>7}{m:>12}  {r.limit:<30}{'pass' if r.passed else 'FAIL'}")
        print(f"  {len(rows) - len(failed)}/{len(rows)} points pass")
        if any(r.limit.endswith("*") for r in rows):
            print("  * from public transcriptions, not verified against the regulation text (docs/photometry.md)")
    return 1 if failed else 0

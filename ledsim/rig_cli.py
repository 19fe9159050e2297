"""`ledsim rig show`: print a rig config in the format `--rig` reads."""
from __future__ import annotations

import argparse

from .rig import RIG_PRESETS


def register(sub) -> None:
    p = sub.add_parser("rig", help="the ego rig: camera, HD module, low/high beams",
                       description="Inspect the ego rig (camera + lamps) config.")
    rs = p.add_subparsers(dest="rig_command", metavar="ACTION")
    show = rs.add_parser("show", help="print a rig config (TOML) to edit and pass back with --rig",
                         description="Print the default rig (or a preset) in the TOML format that --rig reads.",
                         epilog="example:\n  ledsim rig show > my_rig.toml   # edit, then\n"
                                "  ledsim render scenes/demo_street.xml --rig my_rig.toml --pattern checker0.5",
                         formatter_class=argparse.RawDescriptionHelpFormatter)
    show.add_argument("--preset", choices=sorted(RIG_PRESETS), default="nsdd",
                      help="nsdd: the paper's synthetic set-up (HD module 1.5 m from the camera); "
                           "prototype: the real car's roof DMD 0.7 m from the camera (default: nsdd)")
    show.set_defaults(func=_show)
    p.set_defaults(func=lambda a: p.print_help() or 2)


def _show(args) -> int:
    print(RIG_PRESETS[args.preset].read_text(encoding="utf-8"), end="")
    return 0

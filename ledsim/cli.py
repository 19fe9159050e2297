"""ledsim: physically based HD-headlight simulator and night-driving dataset generator.

The command line has one sub-command module per subsystem.

Each module in COMMANDS exposes ``register(subparsers)``; heavy imports (mitsuba,
drjit) happen inside the command functions so ``ledsim --help`` stays instant.
User mistakes raise :class:`ledsim.errors.LedsimError`: one line on stderr, exit 2
(:mod:`ledsim.cli_base`, shared with ``led-depth``).
"""
from __future__ import annotations

import argparse
import importlib
import sys

from .versions import LEDSIM_VERSION as __version__
from .cli_base import Parser, run_main

COMMANDS = [
    "ledsim.render.cli",       # ledsim render
    "ledsim.headlight.cli",    # ledsim headlight show|info
    "ledsim.photometry.cli",   # ledsim photometry info
    "ledsim.rig_cli",          # ledsim rig show
    "ledsim.scenes.cli",       # ledsim scene generate|list
    "ledsim.dataset.cli",      # ledsim dataset generate|verify|stats|preview|export
]

EPILOG = """\
first steps:
  ledsim render scenes/demo_street.xml --pattern checker0.5 --pattern hb --out out/demo
  ledsim headlight show --pattern checker0.5 --out checker.png
  ledsim photometry info photometry/high_beam_r112.ies --check
  ledsim scene generate urban_grid --seed 0 --index 0 --out out/frame0
  ledsim dataset generate configs/default.toml --out out/dataset

Each command has --help with examples. Units: cd (lamps), lux, cd/m^2 (images), metres, degrees.
"""


def build_parser() -> argparse.ArgumentParser:
    parser = Parser(prog="ledsim", description=__doc__.splitlines()[0],
                     epilog=EPILOG, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--version", action="version", version=f"ledsim {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", parser_class=Parser)
    for name in COMMANDS:
        importlib.import_module(name).register(sub)
    return parser


def main(argv: list[str] | None = None) -> int:
    return run_main(build_parser(), argv, "ledsim")


if __name__ == "__main__":
    sys.exit(main())

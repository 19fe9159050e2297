"""ledsim: physically based HD-headlight simulator and night-driving dataset generator.

The command line has one sub-command module per subsystem.

Each module in COMMANDS exposes ``register(subparsers)``; heavy imports (mitsuba,
drjit) happen inside the command functions so ``ledsim --help`` stays instant.
User mistakes raise :class:`ledsim.errors.LedsimError`: one line on stderr, exit 2.
"""
from __future__ import annotations

import argparse
import importlib
import sys

from . import __version__
from .errors import LedsimError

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


class _Parser(argparse.ArgumentParser):
    def error(self, message):  # argparse's own errors: usage line + one line, exit 2
        self.print_usage(sys.stderr)
        self.exit(2, f"{self.prog}: error: {message}\n")


def build_parser() -> argparse.ArgumentParser:
    parser = _Parser(prog="ledsim", description=__doc__.splitlines()[0],
                     epilog=EPILOG, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--version", action="version", version=f"ledsim {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", parser_class=_Parser)
    for name in COMMANDS:
        try:
            module = importlib.import_module(name)
        except ModuleNotFoundError as exc:
            if exc.name == name:
                continue  # subsystem not built yet
            raise
        module.register(sub)
    return parser


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    if not getattr(args, "func", None):
        parser.print_help()
        return 2
    try:
        return int(args.func(args) or 0)
    except LedsimError as exc:
        print(f"ledsim: error: {exc}", file=sys.stderr)
        return exc.exit_code
    except KeyboardInterrupt:
        print("ledsim: interrupted", file=sys.stderr)
        return 130
    except BrokenPipeError:  # `ledsim ... | head`
        sys.stderr.close()
        return 0


if __name__ == "__main__":
    sys.exit(main())

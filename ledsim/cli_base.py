"""What the ``ledsim`` and ``led-depth`` command lines share: argparse's own errors as a usage
line + one error line (exit 2), and one ``main`` turning every error a user can cause into one
line and an exit code.

Exit codes: 0 done, 2 a user mistake (:class:`LedsimError`, a missing / unreadable file), 130
interrupted (Ctrl-C, or SIGTERM from ``kill`` / ``timeout`` / a scheduler, which takes the same
clean-up path: see :mod:`ledsim.signals`). A closed stdout (``ledsim ... | head``) is not an error.
"""
from __future__ import annotations

import argparse
import re
import sys
from typing import Callable

from .errors import LedsimError
from .signals import sigterm_as_interrupt


class Parser(argparse.ArgumentParser):
    def error(self, message):  # argparse's own errors: usage line + one line, exit 2
        self.print_usage(sys.stderr)
        self.exit(2, f"{self.prog}: error: {message}\n")


class DefaultsHelpFormatter(argparse.ArgumentDefaultsHelpFormatter, argparse.RawDescriptionHelpFormatter):
    """Help with each option's default appended, epilogs printed as written. Not appended where it
    says nothing (None, an unset flag) or where the help already states its default."""

    def _get_help_string(self, action):
        if action.default is None or action.default is False or action.default == [] \
                or "default" in (action.help or ""):
            return action.help
        return super()._get_help_string(action)


def add_quiet(parser, what: str) -> None:
    """The quiet flag, one spelling for every command of ``ledsim`` and ``led-depth`` that has one:
    ``--quiet`` / ``-q``, and ``--no-progress``, the name ``ledsim dataset generate`` gave it."""
    parser.add_argument("--quiet", "-q", "--no-progress", dest="quiet", action="store_true",
                        help=f"{what} (--no-progress is the same flag)")


def lamp_file(text: str) -> tuple[str | None, str]:
    """A ``--photometry`` value: ``LAMP=FILE`` -> (LAMP, FILE), or a bare ``FILE`` -> (None, FILE)
    where one lamp is meant. LAMP is a name (letters, digits, _), so ``./a=b.ies`` is a file."""
    lamp, sep, file = text.partition("=")
    if sep and re.fullmatch(r"[A-Za-z_]\w*", lamp):
        if not file:
            raise argparse.ArgumentTypeError(f"expected LAMP=FILE, got {text!r} (no file after '=')")
        return lamp, file
    if not text:
        raise argparse.ArgumentTypeError("expected LAMP=FILE or FILE, got ''")
    return None, text


def run_main(parser: argparse.ArgumentParser, argv: list[str] | None, prog: str, *,
             call: Callable = lambda args: args.func(args), error_text: Callable = str) -> int:
    """Parse ``argv``, run the chosen command via ``call(args)``; its exit status.

    ``error_text`` turns a LedsimError into the line shown after ``PROG: error:``.
    """
    args = parser.parse_args(argv)
    if not getattr(args, "func", None):
        parser.print_help()
        return 2
    try:
        with sigterm_as_interrupt():
            return int(call(args) or 0)
    except LedsimError as exc:
        print(f"{prog}: error: {error_text(exc)}", file=sys.stderr)
        return exc.exit_code
    except (FileNotFoundError, PermissionError, IsADirectoryError) as exc:
        print(f"{prog}: error: {exc.filename or ''}: {exc.strerror or exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print(f"{prog}: interrupted", file=sys.stderr)
        return 130
    except BrokenPipeError:
        sys.stderr.close()
        return 0

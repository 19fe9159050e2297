"""What the ``ledsim`` and ``led-depth`` command lines share: argparse's own errors as a usage
line + one error line (exit 2), and one ``main`` turning every error a user can cause into one
line and an exit code.

Exit codes: 0 done, 2 a user mistake (:class:`LedsimError`, a missing / unreadable file), 130
interrupted (Ctrl-C, or SIGTERM from ``kill`` / ``timeout`` / a scheduler, which takes the same
clean-up path: see :mod:`ledsim.signals`). A closed stdout (``ledsim ... | head``) is not an error.
"""
from __future__ import annotations

import argparse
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

"""SIGTERM stops a long command the way Ctrl-C does.

``kill PID``, ``timeout``, systemd and batch schedulers send SIGTERM; Python's default for it is
to die at once, skipping the clean-up a Ctrl-C gets (staging folders removed, workers stopped,
the resume hint printed). Inside :func:`sigterm_as_interrupt` SIGTERM (and SIGINT) raise
KeyboardInterrupt in the main thread instead, so both signals take one tested path.

The signal is also recorded: a KeyboardInterrupt raised inside a drjit kernel call reaches Python
wrapped in a RuntimeError (``drjit.custom(...)``), which would read as a failed frame. Code that
turns exceptions into failures asks :func:`interrupt_pending` first and stops instead, and any
exception leaving :func:`sigterm_as_interrupt` after a signal leaves it as KeyboardInterrupt.
"""
from __future__ import annotations

import contextlib
import signal
import threading

_received: list[int] = []   # signals caught inside the outermost sigterm_as_interrupt
_depth = 0


def _interrupt(signum, frame):
    _received.append(signum)
    raise KeyboardInterrupt(f"signal {signum}")


def interrupt_pending() -> bool:
    """True once SIGTERM or SIGINT arrived inside :func:`sigterm_as_interrupt` (until it ends):
    whatever is raised after it is the interrupt unwinding, not a failure of its own."""
    return _depth > 0 and bool(_received)


@contextlib.contextmanager
def sigterm_as_interrupt():
    global _depth
    if threading.current_thread() is not threading.main_thread():
        yield   # signal handlers can only be set from the main thread
        return
    old_term = signal.signal(signal.SIGTERM, _interrupt)
    # SIGINT keeps a handler the program set itself; Python's own one is replaced to record it
    old_int = signal.getsignal(signal.SIGINT)
    if old_int is signal.default_int_handler:
        signal.signal(signal.SIGINT, _interrupt)
    _depth += 1
    try:
        yield
    except Exception:
        if _received:
            raise KeyboardInterrupt(f"signal {_received[-1]}") from None
        raise
    finally:
        _depth -= 1
        signal.signal(signal.SIGTERM, old_term)
        if old_int is signal.default_int_handler:
            signal.signal(signal.SIGINT, old_int)
        if _depth == 0:
            _received.clear()

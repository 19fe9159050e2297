"""A testing aid: fail a chosen dataset frame at a chosen stage, as a full disk, a crash or a kill would.

``LEDSIM_DATASET_FAULT="<frame id>=<errno name>|raise|kill[@files|@done]"``, comma-separated:
``files`` (the default) right after the frame's shared ground truth is written, ``done`` after
all its files are.
"""
from __future__ import annotations

import errno
import os

FAULT_ENV = "LEDSIM_DATASET_FAULT"


def maybe_fault(frame: str, stage: str) -> None:
    """Fail here if FAULT_ENV asks for ``frame`` at ``stage``."""
    spec = os.environ.get(FAULT_ENV)
    if not spec:
        return
    for item in spec.split(","):
        fid, _, what = item.partition("=")
        what, _, at = what.partition("@")
        if fid != frame or (at or "files") != stage:
            continue
        if what == "kill":
            os.kill(os.getpid(), 9)
        if what == "raise":
            raise RuntimeError("injected failure")
        code = getattr(errno, what, errno.EIO)
        raise OSError(code, os.strerror(code))

"""The render's ``--out`` folder: written whole or not at all, and replacing only an earlier render.

A render is made in a hidden staging folder beside ``--out`` (``.<out>.partial-<pid>-<random>``)
and put in place at the end. ``--overwrite`` replaces ``--out`` only when it is recognisably an
earlier ledsim render: its ``camera_params.json`` names a ledsim version, and everything in it is a
file a render writes (ground truth and preview at the top, colour files in one folder per
illumination). Any other folder - a project holding the scene, the current folder, a home - is
refused with one line before anything is rendered: nothing the user made is ever deleted. A
symlink ``--out`` is followed: the render behind it is replaced and the link stays a link.
"""
from __future__ import annotations

import ctypes
import errno
import json
import os
import shutil
import tempfile
from pathlib import Path

from ..errors import LedsimError
from ..io import ensure_writable_dir
from ..io.atomic import process_umask
from .render_folder import CAMERA_PARAMS, file_names

STAGING, OLD = "partial", "old"   # ".<out>.partial-<pid>-<random>": a render in progress


def not_a_render(out: Path) -> str | None:
    """Why the folder ``out`` is not recognisably an earlier ledsim render; None when it is one."""
    try:
        params = json.loads((out / CAMERA_PARAMS).read_text(encoding="utf-8"))
    except (OSError, ValueError):
        return f"no readable {CAMERA_PARAMS}"
    if not isinstance(params, dict) or "ledsim" not in (params.get("versions") or {}):
        return f"its {CAMERA_PARAMS} is not one ledsim wrote"
    top, colour = file_names()
    for entry in sorted(out.iterdir()):
        if entry.is_dir() and not entry.is_symlink():
            stray = [p.name for p in sorted(entry.iterdir()) if p.name not in colour or not _plain_file(p)]
            if stray:
                return f"it holds {entry.name}/{stray[0]}, which a render does not write"
        elif entry.name not in top or not _plain_file(entry):
            return f"it holds {entry.name}, which a render does not write"
    return None


def _plain_file(p: Path) -> bool:
    return p.is_file() and not p.is_symlink()


def check_out(out: str | os.PathLike, overwrite: bool) -> Path:
    """The folder a render to ``out`` writes (a symlink followed); refuses, in one line, what a
    render must not replace: a file, a non-empty folder without ``overwrite``, and with it anything
    but an earlier render the user may delete."""
    link = Path(os.path.abspath(out))
    out = Path(os.path.realpath(link))
    where = str(link) if link == out else f"{link} (-> {out})"
    if out.exists() and not out.is_dir():
        raise LedsimError("is a file, not an output folder", source=where)
    cwd = Path(os.path.realpath(Path.cwd()))
    if out.exists() and (cwd == out or out in cwd.parents):   # a render replaces --out: never the folder we are in
        raise LedsimError("is the current folder or holds it; use another --out", source=where)
    if not out.is_dir() or not any(out.iterdir()):
        return out
    if not overwrite:
        raise LedsimError("exists and is not empty; add --overwrite to replace it whole, or use another --out",
                          source=where)
    why = not_a_render(out)
    if why:
        raise LedsimError(f"is not an earlier ledsim render ({why}); --overwrite replaces only a render "
                          f"folder: use another --out", source=where)
    for folder in (out, *(p for p in out.iterdir() if p.is_dir())):
        if not os.access(folder, os.W_OK | os.X_OK):
            raise LedsimError(f"is read-only ({folder.name}); --overwrite does not replace a protected render: "
                              f"make it writable or use another --out", source=where)
    return out


def _staging_pid(name: str, out_name: str) -> int | None:
    for kind in (STAGING, OLD):
        prefix = f".{out_name}.{kind}-"
        if name.startswith(prefix):
            pid = name[len(prefix):].split("-", 1)[0]
            return int(pid) if pid.isdigit() else None
    return None


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    return pid != 0


def remove_stale_staging(out: Path) -> int:
    """Remove staging folders beside ``out`` left by renders that died (killed, power loss).

    Each staging folder names its process; folders of a live process (a render running now) stay.
    """
    n = 0
    parent = out.parent
    if not parent.is_dir():
        return 0
    for p in parent.iterdir():
        pid = _staging_pid(p.name, out.name)
        if pid is not None and p.is_dir() and not p.is_symlink() and not _alive(pid):
            shutil.rmtree(p, ignore_errors=True)
            n += 1
    return n


def make_staging(out: Path) -> Path:
    staging = Path(tempfile.mkdtemp(prefix=f".{out.name}.{STAGING}-{os.getpid()}-", dir=out.parent))
    os.chmod(staging, 0o777 & ~process_umask())
    return staging


def _exchange(a: Path, b: Path) -> bool:
    """Swap two paths in one atomic step (Linux renameat2 RENAME_EXCHANGE); False where unsupported."""
    try:
        libc = ctypes.CDLL(None, use_errno=True)
        fn = libc.renameat2
    except (OSError, AttributeError):
        return False
    at_fdcwd, rename_exchange = -100, 2
    if fn(at_fdcwd, os.fsencode(a), at_fdcwd, os.fsencode(b), rename_exchange) == 0:
        return True
    err = ctypes.get_errno()
    if err in (errno.EINVAL, errno.ENOSYS, errno.ENOTSUP):
        return False
    raise OSError(err, os.strerror(err), str(b))


def put_in_place(staging: Path, out: Path) -> None:
    """``out`` (a real folder, no symlink: see check_out) becomes the staging folder's content whole:
    a reader sees the old render or the new one.

    A new ``out`` is one rename. An existing one is swapped with the staging folder in one atomic
    step, and the old content (now in the staging folder) is removed by the caller. Without
    renameat2 it is two renames, the old content parked as ``.<out>.old-<pid>-...`` between them.
    """
    if not out.exists():
        os.rename(staging, out)
        return
    if _exchange(staging, out):
        return
    old = Path(tempfile.mkdtemp(prefix=f".{out.name}.{OLD}-{os.getpid()}-", dir=out.parent))
    os.rename(out, old / "content")
    os.rename(staging, out)
    shutil.rmtree(old, ignore_errors=True)


def in_staging(out, overwrite: bool, write_into):
    """``write_into(staging)`` into a hidden staging folder beside ``out``, then put in place of
    ``out`` whole (never a mix of two renders, nothing left behind on an error); returns its result."""
    out = check_out(out, overwrite)
    ensure_writable_dir(out.parent)
    remove_stale_staging(out)
    staging = None
    try:   # the staging folder is made inside the try: a SIGTERM right after it is made still removes it
        staging = make_staging(out)
        result = write_into(staging)
        try:
            put_in_place(staging, out)
        except OSError as exc:
            raise LedsimError(f"cannot put the render in place ({exc.strerror or exc}); nothing was changed",
                              source=str(out)) from None
    finally:
        if staging is not None:
            shutil.rmtree(staging, ignore_errors=True)
    return result

"""Pick the Mitsuba variant: cuda_ad_rgb on a GPU, llvm_ad_rgb on a CPU, scalar_rgb as a fallback.

drjit's LLVM backend aborts the whole process (not a Python exception) with libLLVM <= 15, so
each candidate is probed once in a subprocess before this process commits to it. Debian's
libllvm19 is pinned through DRJIT_LIBLLVM_PATH when present (drjit would otherwise take the
first libLLVM it finds). ``LEDSIM_VARIANT`` forces a variant.
"""
from __future__ import annotations

import functools
import glob
import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

from ..errors import LedsimError

CANDIDATES = ("cuda_ad_rgb", "llvm_ad_rgb", "scalar_rgb")
_PROBE = ("import mitsuba as mi, sys; mi.set_variant(sys.argv[1]); "
          "s = mi.load_dict({'type': 'scene', 'integrator': {'type': 'path', 'max_depth': 2}, "
          "'sensor': {'type': 'perspective', 'film': {'type': 'hdrfilm', 'width': 4, 'height': 4}}, "
          "'shape': {'type': 'sphere', 'center': [0, 0, 3]}, 'light': {'type': 'constant'}}); "
          "import drjit as dr; dr.eval(mi.render(s, spp=1)); print('ok')")


def pin_libllvm() -> str | None:
    """Point drjit at a libLLVM newer than 15 (the newest found) unless the user already did."""
    if os.environ.get("DRJIT_LIBLLVM_PATH"):
        return os.environ["DRJIT_LIBLLVM_PATH"]
    found = []
    for pattern in ("/usr/lib/x86_64-linux-gnu/libLLVM-*.so*", "/usr/lib/aarch64-linux-gnu/libLLVM-*.so*",
                    "/usr/lib/*/libLLVM.so.*", "/usr/lib/llvm-*/lib/libLLVM*.so*", "/usr/local/lib/libLLVM*.so*"):
        for path in glob.glob(pattern):
            digits = "".join(ch if ch.isdigit() else " " for ch in os.path.basename(path)).split()
            if digits and int(digits[0]) > 15:
                found.append((int(digits[0]), path))
    if not found:
        return None
    path = max(found)[1]
    os.environ["DRJIT_LIBLLVM_PATH"] = path
    return path


def _has_gpu() -> bool:
    return os.path.exists("/dev/nvidia0") or shutil.which("nvidia-smi") is not None


def _cache_file() -> Path:
    root = Path(os.environ.get("XDG_CACHE_HOME", Path.home() / ".cache")) / "ledsim"
    return root / "variants.json"


def _cache_key(variant: str) -> str:
    import mitsuba as mi   # heavy and variant-bound: loaded only where a render runs

    return "|".join([variant, mi.__version__, sys.executable, os.environ.get("DRJIT_LIBLLVM_PATH", "")])


@functools.lru_cache(maxsize=None)
def probe(variant: str) -> bool:
    """Does ``variant`` render here? Asked once per machine set-up (cached in ~/.cache/ledsim)."""
    if variant.startswith("scalar"):
        return True
    if variant.startswith("cuda") and not _has_gpu():
        return False
    key, cache = _cache_key(variant), _cache_file()
    try:
        known = json.loads(cache.read_text())
    except (OSError, ValueError):
        known = {}
    if key in known:
        return bool(known[key])
    try:
        out = subprocess.run([sys.executable, "-c", _PROBE, variant], capture_output=True, text=True,
                             timeout=300, env=os.environ.copy())
        works = out.returncode == 0 and out.stdout.strip().endswith("ok")
    except (OSError, subprocess.TimeoutExpired):
        return False
    try:
        known[key] = works
        cache.parent.mkdir(parents=True, exist_ok=True)
        tmp = cache.with_suffix(f".{os.getpid()}.tmp")
        tmp.write_text(json.dumps(known, indent=1))
        os.replace(tmp, cache)
    except OSError:
        pass  # a read-only home only costs the probe next time
    return works


def choose_variant(requested: str | None = None) -> tuple[str, str]:
    """Return (variant, why) and make it mitsuba's variant.

    The choice is cached per request; setting it is not, so a process that asked for another
    variant in between (a resume check, a test) renders with the one this call returns.
    """
    import mitsuba as mi   # heavy and variant-bound: loaded only where a render runs

    variant, why = _choose(requested or os.environ.get("LEDSIM_VARIANT") or None)
    if mi.variant() != variant:
        mi.set_variant(variant)
    return variant, why


@functools.lru_cache(maxsize=None)
def _choose(requested: str | None) -> tuple[str, str]:
    import mitsuba as mi   # heavy and variant-bound: loaded only where a render runs

    pin_libllvm()
    if requested:
        if requested not in mi.variants():
            raise LedsimError(f"unknown Mitsuba variant {requested!r} (available: {', '.join(mi.variants())})")
        if not probe(requested):
            raise LedsimError(f"Mitsuba variant {requested!r} does not run here"
                              + (" (drjit's LLVM backend needs libLLVM > 15: apt-get install libllvm19)"
                                 if requested.startswith("llvm") else ""))
        mi.set_variant(requested)
        return requested, "requested"
    for variant in CANDIDATES:
        if variant in mi.variants() and probe(variant):
            mi.set_variant(variant)
            why = {"cuda_ad_rgb": "GPU found", "llvm_ad_rgb": "CPU (LLVM JIT)"}.get(variant)
            if variant == "scalar_rgb":
                why = ("fallback: no working LLVM backend (install libllvm19 or set DRJIT_LIBLLVM_PATH "
                       "to a libLLVM > 15 for a ~10x faster CPU render)")
                print(f"ledsim: warning: using scalar_rgb, {why}", file=sys.stderr)
            return variant, why
    raise LedsimError("no Mitsuba variant works on this machine")


def set_thread_count(threads: int) -> None:
    """drjit's worker threads for this process (rendering and scene loading)."""
    import drjit as dr   # with Mitsuba: loaded only where a render runs

    # At least 2: with a pool of one thread, mi.load_file's parallel loading of a scene
    # with many files (PLY meshes, textures) deadlocks (drjit 1.5 / mitsuba 3.9.1).
    dr.set_thread_count(max(int(threads), 2))


def kernel_counts() -> dict[str, int]:
    """drjit's kernel launches so far in this process: ``launches``, ``from_disk`` (not in the
    in-memory cache, found in drjit's on-disk cache) and ``compiled`` (in neither: LLVM / PTX ran);
    a frame's are the difference of two calls (:func:`kernels_between`). All zero in scalar_rgb."""
    import drjit as dr   # with Mitsuba: loaded only where a render runs

    try:
        # soft misses: found on disk; hard misses: compiled - two disjoint counts (checked: a kernel
        # compiled in one process is one hard miss, in the next process with its disk cache one soft)
        launches, soft, hard = dr.detail.launch_stats()
    except (AttributeError, RuntimeError):   # a drjit without the counters, or no JIT backend
        return {"launches": 0, "from_disk": 0, "compiled": 0}
    return {"launches": int(launches), "from_disk": int(soft), "compiled": int(hard)}


def kernels_between(before: dict[str, int], after: dict[str, int]) -> dict[str, int]:
    """Kernel counts of the work between two :func:`kernel_counts`, with ``cache_hits`` (launches
    whose kernel was already in memory)."""
    out = {k: after[k] - before[k] for k in before}
    out["cache_hits"] = out["launches"] - out["from_disk"] - out["compiled"]
    return out

"""Image sizes checked before anything is allocated: one line instead of gigabytes and a crash.

A render's peak memory is a base plus a cost per pixel, independent of spp (drjit renders one
wavefront); both were measured (docs/render.md, Bad input) and the estimate below keeps a margin
over them. drjit indexes arrays with 32 bits, so one wavefront (width x height x spp samples)
must stay below 2^32.
"""
from __future__ import annotations

import os

from ..errors import LedsimError
from .settings import lit_lamps

BYTES_PER_PIXEL = 256
BASE_BYTES = 600e6
MAX_SAMPLES = 2 ** 32 - 1


def available_memory() -> float | None:
    """Bytes this machine can give a new process now (MemAvailable), else its RAM, else None."""
    try:
        with open("/proc/meminfo") as fh:
            for line in fh:
                if line.startswith("MemAvailable:"):
                    return float(line.split()[1]) * 1024
    except OSError:
        pass
    try:
        return float(os.sysconf("SC_PHYS_PAGES") * os.sysconf("SC_PAGE_SIZE"))
    except (ValueError, OSError, AttributeError):
        return None


def needed_bytes(width: int, height: int) -> float:
    return BASE_BYTES + BYTES_PER_PIXEL * float(width) * float(height)


def check_frame_size(width: int, height: int, spp: int, *, processes: int = 1) -> None:
    """Raise a one-line LedsimError if ``processes`` renders of this size cannot fit here (memory;
    the sample counts are :func:`check_render_samples`)."""
    need, have = processes * needed_bytes(width, height), available_memory()
    if have is not None and need > have:
        who = f"{processes} workers rendering " if processes > 1 else ""
        raise LedsimError(f"{who}{width}x{height} images need about {need / 1e9:.1f} GB of memory and "
                          f"{have / 1e9:.1f} GB is available; use a smaller image" +
                          (" or fewer --workers" if processes > 1 else ""))


def check_samples(width: int, height: int, spp: int, what: str) -> None:
    """One pass of ``width`` x ``height`` pixels at ``spp`` (the count the sampler renders) must
    stay within drjit's 32-bit sample index; ``what`` names the option that set the count."""
    samples = int(width) * int(height) * int(spp)
    if samples > MAX_SAMPLES:
        raise LedsimError(f"{what}: {width}x{height} px at {spp} spp is {samples:.3g} samples per pass, more than "
                          f"drjit's 2^32 per render; at most {MAX_SAMPLES // (int(width) * int(height))} spp fit "
                          f"this image: use fewer samples or a smaller image")


def check_render_samples(settings, rig, illuminations) -> None:
    """Every pass of a frame below 2^32 samples, before anything is rendered: the rendered image
    (the trainer's window when there is one) at the scene lights' count and, with light groups,
    at the ego traces' count (the illumination with the most lamps sets it)."""
    window = settings.window
    width, height = (window.width, window.height) if window is not None else (rig.camera.width, rig.camera.height)
    check_samples(width, height, settings.scene_spp, "spp")
    if settings.light_groups:
        most = max([len(lit_lamps(rig, ill)) for ill in illuminations] + [1])
        check_samples(width, height, settings.lamp_spp(most),
                      f"ego_spp ({settings.ego_spp_per_lamp} per lamp x {most} lamps, rounded for {settings.sampler})")

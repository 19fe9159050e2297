"""`ledsim render`'s folder layout, written from a RenderRecord: the ground truth and
``camera_params.json`` / ``preview.png`` at the top, each illumination's colour files and road glare
in ``<illumination name>/`` (docs/architecture.md, Render outputs).

:func:`write_render_folder` writes a finished record (``ledsim.api.Render.write``);
:func:`render_into_folder` renders and writes the same files part by part on one I/O thread while
the next image renders (``ledsim render``). Both write into a folder the caller made; putting it in
place whole is render/out_folder.py's.
"""
from __future__ import annotations

from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

from ..spectra import luminance
from . import outputs
from .exposure import Exposure, describe, metered_white
from .preview import write_preview

CAMERA_PARAMS, PREVIEW, GLARE = "camera_params.json", "preview.png", "glare.json"
RAW_FILES = tuple(outputs.RAW_FILE + ext for ext in (".png", ".npy"))   # the rig's sensor: 2-D or mosaic stack


def file_names() -> tuple[set[str], set[str]]:
    """(names at the top of a render folder, names in its illumination folders)."""
    top = {name + ext for name, ext in outputs.GROUND_TRUTH_FILES.items()} | {CAMERA_PARAMS, PREVIEW}
    return top, {name + ext for name, ext in outputs.COLOUR_FILES.items()} | {GLARE, *RAW_FILES}


def write_render_folder(record, illuminations, folder: Path, *, preview: bool = True, exposure=None) -> None:
    """A finished RenderRecord's files into ``folder``; ``exposure``: an
    :class:`~ledsim.render.exposure.Exposure` (default: the rig's fixed white point)."""
    exposure = exposure or Exposure(record.rig.camera.exposure_white_cd_m2)
    _write_ground_truth(record, folder)
    metered = {ill.spec: _white_point(record, ill, exposure) for ill in illuminations}
    ldr = {ill.name: _write_illumination(record, ill, folder, metered[ill.spec][0]) for ill in illuminations}
    _write_summary(record, illuminations, folder, ldr, preview, exposure, {k: w for k, (w, _) in metered.items()},
                   {k: r for k, (_, r) in metered.items()})


def render_into_folder(renderer, illuminations, folder: Path, *, preview: bool = True, exposure=None,
                       log=print):
    """Render into ``folder``: the ground truth, each illumination's colour files and glare, then
    camera_params.json and the preview; returns the RenderRecord. Files are written on one I/O
    thread, in order, while the next image renders: the record it gets is plain data, and
    everything that touches the Mitsuba scene stays on this thread (tests/test_io_thread.py)."""
    exposure = exposure or Exposure(renderer.rig.camera.exposure_white_cd_m2)
    ldr, whites, regions = {}, {}, {}

    def colour(ill, rec, white):
        ldr[ill.name] = _write_illumination(rec, ill, folder, white)

    with ThreadPoolExecutor(max_workers=1, thread_name_prefix="ledsim-io") as io:
        pending = []

        def on_image(ill, rec):   # the ground truth (what auto exposure meters) comes before the first image
            whites[ill.spec], regions[ill.spec] = _white_point(rec, ill, exposure)
            pending.append(io.submit(colour, ill, rec, whites[ill.spec]))
            log(f"  {ill.spec:<16} {rec.stats.render_s[ill.spec]:6.2f} s render, "
                f"mean {float(luminance(rec.images[ill.spec]).mean()):.4g} cd/m^2, white {whites[ill.spec]:.4g} cd/m^2")

        record = renderer.record(illuminations, on_image=on_image, on_ground_truth=lambda rec: pending.append(
            io.submit(_write_ground_truth, rec, folder)))
        for fut in pending:
            fut.result()
    _write_summary(record, illuminations, folder, ldr, preview, exposure, whites, regions)
    return record


def _write_ground_truth(record, folder: Path) -> None:
    paths = {modality: folder / f"{modality}{ext}" for modality, ext in outputs.GROUND_TRUTH_FILES.items()}
    outputs.write_ground_truth_files(paths, record.ground_truth)


def _write_illumination(record, illumination, folder: Path, white_cd_m2: float):
    """One illumination's folder: the camera's 8-bit image at ``white_cd_m2`` (through the sensor
    model where the rig enables it), the colour files and the glare at other road users' eyes
    (docs/glare.md); returns the 8-bit image."""
    rig, img, out = record.rig, record.images[illumination.spec], folder / illumination.name
    ldr, raw = outputs.camera_ldr(img, white_cd_m2, rig, (record.settings.seed, illumination.name))
    paths = {modality: out / f"{modality}{ext}" for modality, ext in outputs.colour_files(raw, rig).items()}
    outputs.write_colour_files(paths, img, ldr, raw)
    outputs.write_json(out / GLARE, record.glare[illumination.spec])
    return ldr


def _white_point(record, illumination, exposure) -> tuple[float, object]:
    """(white point in cd/m^2, the pixels metered or None) of one illumination's image under ``exposure``."""
    if not exposure.auto:
        return exposure.white_cd_m2, None
    return metered_white(record.images[illumination.spec], record.ground_truth.headlight_visible > 0,
                         record.rig.camera.exposure_white_cd_m2)


def _write_summary(record, illuminations, folder: Path, ldr: dict, preview: bool, exposure,
                   whites: dict, regions: dict) -> None:
    """camera_params.json and (``preview``) preview.png of a finished record; ``whites`` / ``regions``:
    each illumination's white point and metered pixels (:func:`_white_point`)."""
    params = outputs.camera_params(record, [i.spec for i in illuminations],
                                   exposure=describe(whites, regions) if exposure.auto else None,
                                   white_cd_m2=exposure.white_cd_m2)
    outputs.write_json(folder / CAMERA_PARAMS, params)
    if preview:
        write_preview(folder / PREVIEW, ldr, record.ground_truth.depth_z, {i.name: whites[i.spec] for i in illuminations},
                      windowed=record.settings.window is not None)

"""The pattern's reference image: what the camera sees of the HD module's pattern on a plane at a
reference distance, for a dataset's rig, camera and window.

Structured-light decoders compare the image with where the pattern would be: a cell's offset from
its place on a reference plane is the parallax that encodes depth (``f * b / Z`` pixels). For a
fixed rig that place is one fixed image, so a network given it as an input channel
(``extra_channels = ["reference"]``, led_depth/models/position.py) can learn the offset instead of
memorising the pattern's position per pixel.

The image is rendered by ledsim itself: a white Lambertian plane facing the camera at
:data:`REFERENCE_DISTANCE_M`, lit by the folder's illumination alone (no ambient, no scene lights),
with the dataset's rig, frame size and window, then the luminance divided by its 99th percentile
over lit pixels, clipped to [0, 1] and gamma-encoded like the camera's 8-bit images (exponent
1 / 2.2), so the cells far from the module's hot spot stay visible (the lens model's blur and
vignetting included). It is
deterministic per dataset and kept in the model's state, so a checkpoint carries it.
"""
from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from .errors import LedDepthError
from .protocol import Protocol

# A middle distance of the protocol's 0-100 m range, where a checker1.0 cell is still resolved: any
# fixed plane gives the same information (the pattern's place for a fixed rig), shifted by parallax.
REFERENCE_DISTANCE_M = 20.0
REFERENCE_SPP = 16
_PLANE_HALF_WIDTH_M, _PLANE_HALF_HEIGHT_M = 400.0, 200.0   # fills any camera's view at any distance


def plane_scene(distance_m: float):
    """A white diffuse plane at ``distance_m`` ahead of the rig's default camera (world: x forward,
    z up), its normal toward the camera."""
    from ledsim.scenes.spec import MeshShape, SceneSpec

    w, h, x = _PLANE_HALF_WIDTH_M, _PLANE_HALF_HEIGHT_M, float(distance_m)
    vertices = np.array([[x, -w, -h], [x, w, -h], [x, w, h], [x, -w, h]], np.float32)
    faces = np.array([[0, 2, 1], [0, 3, 2]], np.int32)   # wound so the normal is -x
    return SceneSpec(f"reference plane at {distance_m:g} m", [MeshShape("wall.0", vertices, faces, "lane_paint")])


def dataset_config(root) -> dict:
    path = Path(root) / "dataset.json"
    try:
        return json.loads(path.read_text())["config"]
    except (OSError, ValueError, KeyError, TypeError) as exc:
        raise LedDepthError(f"a reference image needs a ledsim dataset's dataset.json ({type(exc).__name__}: {exc})",
                            source=str(path)) from None


def reference_image(root, illumination: str, protocol: Protocol | None = None,
                    distance_m: float = REFERENCE_DISTANCE_M) -> np.ndarray:
    """(h, w) float32 in [0, 1]: the folder's pattern on the reference plane, as the network sees its
    frames (the dataset's window, then ``protocol``'s crop and resize when the frames need them)."""
    import ledsim
    from ledsim.errors import LedsimError
    from ledsim.render.window import Window

    cfg = dataset_config(root)
    spec = cfg.get("illuminations", {}).get(illumination)
    if spec is None or "," in illumination:
        raise LedDepthError(f"a reference image needs one illumination folder of the dataset "
                            f"({', '.join(cfg.get('illuminations', {}))}), not {illumination!r}", source=str(root))
    window = cfg.get("window")
    try:   # the dataset's own window, rectangles included (its to_json record)
        film = Window.make(window["crop"], window["size"], cfg["width"], cfg["height"]) if window else None
        r = ledsim.render_scene(plane_scene(distance_m), [spec], rig=cfg.get("rig"), width=cfg["width"],
                                height=cfg["height"], window=film, spp=REFERENCE_SPP, ambient_lux=0.0, seed=0)
    except LedsimError as exc:
        raise LedDepthError(f"cannot render the reference image of {illumination} ({exc})", source=str(root)) from None
    y = np.nan_to_num(r.luminance(spec), nan=0.0, posinf=0.0)
    lit = y[y > 0]
    if not lit.size:
        raise LedDepthError(f"illumination {illumination} ({spec}) lights nothing of the reference plane",
                            source=str(root))
    ref = (np.clip(y / np.percentile(lit, 99), 0.0, 1.0) ** (1 / 2.2)).astype(np.float32)
    p = (protocol or Protocol(crop=None, size=None)).for_frame(*ref.shape, window)
    return p.image(ref)[0].numpy()

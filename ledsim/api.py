"""ledsim from Python: render a scene or a procedural frame under illuminations, get numpy arrays.

    import ledsim
    r = ledsim.render_scene("scenes/wall.xml", ["checker0.5", "hb"], params={"distance": 20},
                      width=160, height=90, spp=4)
    r.images["checker0.5"]        # (H, W, 3) float32, linear RGB in cd/m^2
    r.luminance("hb")             # (H, W) float32, cd/m^2
    r.ldr["hb"]                   # (H, W, 3) uint8, the camera's 8-bit image (what ldr_color.png holds)
    r.depth, r.normals, r.semantic, r.instance, r.headlight_uv, r.K, r.camera_to_world
    r.write("out/wall20")         # the files of `ledsim render --out`, written by the same writers

    r = ledsim.render_scene(("urban_grid", 0, 12), ["hb"])   # a procedural frame: (map, seed, index)

(``ledsim.render`` is the renderer's package, hence the name ``render_scene``.) The options are
``ledsim render``'s (``ledsim render --help``), checked by the same code
(``render.cli.render_setup``): a bad one raises a one-line :class:`~ledsim.errors.LedsimError`
before anything is loaded. For many scenes with one rig, ``ledsim.render.SceneRenderer`` keeps the
lamps between scenes; ``ledsim dataset generate`` writes whole datasets.

The package root re-exports this module, so every ``import ledsim.<anything>`` (led_depth's too)
runs it: it imports the renderer and the scenes only when a function here is called, which keeps
``import ledsim`` light (the whole render stack would cost it several times its import time).
"""
from __future__ import annotations

import inspect
from dataclasses import dataclass
from functools import cached_property
from pathlib import Path

import numpy as np

from .errors import LedsimError
from .spectra import luminance


@dataclass(frozen=True)
class Render:
    """One scene rendered under several illuminations, with its ground truth (all numpy).

    Images are keyed by illumination spec (``"checker0.5"``); ground truth is per scene. Units:
    cd/m^2, metres, pixels; camera axes OpenCV (x right, y down, z forward)."""
    record: object                 # the render.record.RenderRecord it all comes from
    illuminations: tuple           # the headlight.Illumination of each image, in render order

    @property
    def images(self) -> dict[str, np.ndarray]:
        """Spec -> (H, W, 3) float32 linear RGB, cd/m^2 (luminance Y = ledsim.spectra.luminance)."""
        return self.record.images

    def luminance(self, spec: str) -> np.ndarray:
        return luminance(self.images[self._spec(spec)])

    @cached_property
    def ldr(self) -> dict[str, np.ndarray]:
        """Spec -> (H, W, 3) uint8: the rig camera's 8-bit image, as ``ldr_color.png`` holds it."""
        from .render.outputs import illumination_ldr   # on use: `import ledsim` stays light (module doc)

        return {ill.spec: illumination_ldr(self.record, ill)[0] for ill in self.illuminations}

    @property
    def depth(self) -> np.ndarray:
        """(H, W) z-depth, metres (distance to the image plane), inf for sky."""
        return self.record.ground_truth.depth_z

    @property
    def distance(self) -> np.ndarray:
        """(H, W) radial distance to the camera centre, metres, inf for sky."""
        return self.record.ground_truth.depth_radial

    @property
    def normals(self) -> np.ndarray:
        """(H, W, 3) unit normals in the camera frame (OpenCV axes), 0 for sky."""
        return self.record.ground_truth.normals

    @property
    def semantic(self) -> np.ndarray:
        """(H, W) uint8 class ids of ledsim.semantics.CLASSES (cityscapes_ids() maps them)."""
        return self.record.ground_truth.semantic

    @property
    def instance(self) -> np.ndarray:
        """(H, W) uint16 instance ids, 0 = none; ``instance_keys`` names them."""
        return self.record.ground_truth.instance

    @property
    def instance_keys(self) -> dict[int, str]:
        return dict(self.record.ground_truth.instance_keys)

    @property
    def headlight_uv(self) -> np.ndarray:
        """(H, W, 2) HD-module pixel (column, row) lighting each camera pixel, NaN where nothing is hit."""
        gt = self.record.ground_truth
        return np.stack([gt.headlight_u, gt.headlight_v], axis=-1)

    @property
    def headlight_visible(self) -> np.ndarray:
        """(H, W) bool: the HD module reaches the pixel's surface (in its field, not in shadow)."""
        return self.record.ground_truth.headlight_visible > 0

    def lit_by(self, matrix) -> np.ndarray:
        """(H, W) bool: the pixels whose surface the HD module reaches from a module pixel that
        ``matrix`` (rows x cols of the module, e.g. ``headlight.pattern_matrix``) switches on (> 0.5)."""
        module = self.record.module
        matrix = np.asarray(matrix)
        if matrix.shape != (module.rows, module.cols):
            raise LedsimError(f"matrix is {matrix.shape}, the HD module is {module.rows} x {module.cols}")
        gt = self.record.ground_truth
        col = np.clip(np.floor(np.nan_to_num(gt.headlight_u)), 0, module.cols - 1).astype(int)
        row = np.clip(np.floor(np.nan_to_num(gt.headlight_v)), 0, module.rows - 1).astype(int)
        return self.headlight_visible & (matrix[row, col] > 0.5)

    @property
    def K(self) -> np.ndarray:
        """(3, 3) intrinsics of the images in pixels (pixel i spans [i, i+1]); ``K_opencv``: centres at i."""
        return self.record.camera.K

    @property
    def K_opencv(self) -> np.ndarray:
        return self.record.camera.K_opencv

    @property
    def camera_to_world(self) -> np.ndarray:
        """(4, 4) OpenCV camera axes -> world (metres, z up)."""
        return self.record.camera.camera_to_world_opencv

    @property
    def world_to_camera(self) -> np.ndarray:
        return self.record.camera.world_to_camera_opencv

    def _spec(self, spec: str) -> str:
        if spec not in self.images:
            raise LedsimError(f"no image for illumination {spec!r} (rendered: {', '.join(self.images)})")
        return spec

    def write(self, out, *, overwrite: bool = False, preview: bool = True) -> Path:
        """Write ``ledsim render --out``'s folder (whole and atomically; ``overwrite`` replaces only
        an earlier render); returns its path."""
        from .render.out_folder import in_staging   # on use: `import ledsim` stays light (module doc)
        from .render.render_folder import write_render_folder   # on use, as above

        in_staging(out, overwrite,
                   lambda staging: write_render_folder(self.record, self.illuminations, staging, preview=preview))
        return Path(out)


def _scene_of(scene, params):
    """A scene path or description as SceneRenderer takes it, and its XML parameters."""
    from .scenes.spec import SceneSpec   # on use: `import ledsim` stays light (module doc)

    if isinstance(scene, (str, Path)):
        return str(scene), {k: str(v) for k, v in (params or {}).items()}
    if params:
        raise LedsimError("params set an XML scene's <default>s; a scene description has none")
    if isinstance(scene, SceneSpec):
        return scene, {}
    if isinstance(scene, tuple) and len(scene) == 3:
        from .scenes import MAP_NAMES, generate_frame   # on use: `import ledsim` stays light (module doc)

        map_name, seed, index = scene
        if map_name not in MAP_NAMES:
            raise LedsimError(f"unknown map {map_name!r} (maps: {', '.join(MAP_NAMES)})")
        if not all(isinstance(v, int) and not isinstance(v, bool) and v >= 0 for v in (seed, index)):
            raise LedsimError(f"a procedural frame's seed and index are whole numbers >= 0, not {seed!r}, {index!r}")
        return generate_frame(map_name, seed, index), {}
    raise LedsimError(f"scene must be an XML path, a SceneSpec or (map, seed, index), not {scene!r}")


def render_setup_of(illuminations, options: dict, rig=None):
    """(rig, RenderSettings, illuminations) of render_scene's arguments, checked as ``ledsim render``
    checks its options; LedsimError naming an option it does not have."""
    from .render.cli import render_setup   # on use: `import ledsim` stays light (module doc)

    if isinstance(illuminations, str):
        illuminations = [illuminations]
    known = set(inspect.signature(render_setup).parameters) - {"specs", "rig"}
    if set(options) - known:
        raise LedsimError(f"render_scene() has no option {', '.join(sorted(set(options) - known))} "
                          f"(options: {', '.join(sorted(known))})")
    return render_setup(list(illuminations), rig=rig, **options)


def render_scene(scene, illuminations=("checker0.5", "hb"), *, params: dict | None = None, rig=None,
                 **options) -> Render:
    """Render ``scene`` under each illumination, plus its ground truth.

    ``scene``: a Mitsuba XML path (``params``: its ``<default>`` values, like ``-D``), a
    :class:`~ledsim.scenes.spec.SceneSpec` (``ledsim.scenes.generate_frame``) or a procedural
    frame ``(map, seed, index)``. ``illuminations``: spec strings (``"checker0.5"``, ``"hb"``,
    ``"image:my.png"``, ``"checker0.5+lb"``). ``rig``: a Rig, a TOML file or a preset (default nsdd).
    ``options``: ``ledsim render``'s, by their Python names - spp, seed, width, height, window
    ("640:160"), max_depth, ambient_lux, module, photometry ({lamp: file}), variant, sampler,
    light_groups, ego_spp, denoise, relight.
    """
    from .render.renderer import SceneRenderer   # on use: `import ledsim` stays light (module doc)

    rig, settings, ills = render_setup_of(illuminations, options, rig)   # every check before any loading
    scene, params = _scene_of(scene, params)
    record = SceneRenderer(scene, rig, settings, scene_params=params).record(ills)
    return Render(record, tuple(ills))


__all__ = ["Render", "render_scene"]

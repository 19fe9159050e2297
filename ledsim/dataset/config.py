"""Dataset configs (TOML): which maps / scenes, splits, frame counts, image size, spp, illuminations.

    seed = 0                      # dataset seed; frame k of map m gets seed hash(seed, m, k)
    frames_per_map = 4            # frames per map and illumination (NSDD: 4,999)
    width = 160                   # image size (default: the rig's, 1920 x 1080)
    height = 90
    spp = 4                       # default 16
    max_depth = 3
    ambient_lux = 0.5
    rig = "nsdd"                  # rig preset or TOML file (relative to this config)
    module = "nsdd"               # HD-module preset (optional; "dmd" shows checker0.25)

    sampler = "ldsampler"         # pixel sampler (sampling.py: ldsampler, multijitter, independent)
    light_groups = true           # scene lights once per frame, shared by the illuminations (render/groups.py)
    ego_spp = 4                   # ego-lamp images: samples per lit lamp (default: spp / 4)
    denoise = "scene-lights"      # OIDN on the scene's own lights, never the ego lamps (render/denoise.py; default "none")
    relight = false               # pattern images composed from one trace of the HD module's light
                                  # (render/relight.py: exact, same noise); HB stays a true render
    cull = false                  # drop geometry no camera ray / lamp shadow in view involves (scenes/culling.py)
    share_kernels = true          # pad procedural frames so a map's frames reuse the render kernels (render/structure.py)

    [window]                      # optional: render only the trainer's centre crop (see render/window.py)
    crop = 640                    # side of the centred square, pixels of the width x height frame
    size = 320                    # rendered side (or [h, w] for both keys)

    [illuminations]               # top-level folder -> illumination spec (default HB = hb, Pattern = checker0.5)
    HB = "hb"
    Pattern = "checker0.5"
    # Scene = "scene-lights"      # the scene's own lights alone, the image HB and Pattern add their
                                  # ego lamps to (light groups only): inputs recomposed at load time

    [[maps]]                      # one table per map; its folder is <illumination>/<split>/<name>
    name = "town01"
    split = "train"               # train | val | test
    map = "town01"                # a procedural map of ledsim.scenes ...
    # scene = "../scenes/wall.xml"   ... or a fixed Mitsuba XML scene (relative to this config)
    # frames = 10                 # overrides frames_per_map
    # [maps.params]               # XML <default> parameters (fixed scenes), e.g. distance = 10
    # [maps.vary]                 # per-frame uniform draws from the frame seed, e.g. distance = [5, 40]

Every check runs before anything is written: a bad config is one :class:`LedsimError` line.
"""
from __future__ import annotations

import dataclasses
import hashlib
import json
import re
from dataclasses import dataclass, field
from pathlib import Path

from ..errors import LedsimError
from ..headlight import module_preset, parse_illumination, pattern_matrix
from ..headlight.patterns import SCENE_LIGHTS
from ..io.fields import Table
from ..io.files import file_sha256
from ..io.toml import read_toml
from ..render.settings import RenderSettings
from ..render.window import Window
from ..rig import RIG_PRESETS, Rig
from ..scenes import MAP_NAMES
from ..sampling import DEFAULT_SAMPLER

SPLITS = ("train", "val", "test")
DEFAULT_ILLUMINATIONS = {"HB": "hb", "Pattern": "checker0.5"}
_TOP_KEYS = {"name", "seed", "frames_per_map", "width", "height", "spp", "max_depth", "ambient_lux", "rig",
             "module", "illuminations", "maps", "variant", "window", "sampler", "light_groups", "ego_spp",
             "denoise", "relight", "cull", "share_kernels"}
_MAP_KEYS = {"name", "split", "map", "scene", "frames", "params", "vary"}
_NAME = re.compile(r"[A-Za-z0-9][A-Za-z0-9_.+-]*")


@dataclass(frozen=True)
class MapConfig:
    name: str                     # folder name under <illumination>/<split>/
    split: str
    frames: int
    procedural: str | None = None     # ledsim.scenes map name
    scene: str | None = None          # fixed XML scene (absolute path)
    params: dict = field(default_factory=dict)
    vary: dict = field(default_factory=dict)   # param -> (lo, hi)

    @property
    def source(self) -> str:
        return f"map:{self.procedural}" if self.procedural else f"scene:{Path(self.scene).name}"


# the top-level keys that are the render's settings, under RenderSettings' own names, fingerprinted
# (share_kernels is not: padding changes no image beyond float rounding, tests/test_frame_kernels.py;
# like the thread count it is how a frame is computed, not what it holds)
RENDER_KEYS = ("spp", "max_depth", "ambient_lux", "variant", "window", "sampler", "light_groups", "ego_spp",
               "denoise", "relight")


@dataclass(frozen=True)
class DatasetConfig:
    name: str
    seed: int
    width: int
    height: int
    rig: str | None                   # preset name or absolute path
    module: str | None
    illuminations: dict               # folder -> spec, in order (the first holds the shared ground truth)
    maps: tuple[MapConfig, ...]
    render: RenderSettings = RenderSettings()   # every frame's, but for its seed (frame_settings)
    source: str = ""
    cull: bool = False                # procedural frames culled by ledsim.scenes.culling

    def __getattr__(self, name):
        # cfg.spp is cfg.render.spp: the render settings have one owner, and readers of the
        # config's keys (led_depth, the tests) read them under the keys' names
        if name in RENDER_KEYS:
            return getattr(self.render, name)
        raise AttributeError(f"{type(self).__name__!r} object has no attribute {name!r}")

    def frame_settings(self, seed: int, variant: str | None = None) -> RenderSettings:
        """The renderer's settings of a frame rendered with ``seed`` (``variant``: resolved by the caller)."""
        return dataclasses.replace(self.render, seed=seed, variant=variant or self.render.variant)

    @property
    def total_frames(self) -> int:
        return sum(m.frames for m in self.maps)

    def to_json(self) -> dict:
        """What identifies the dataset's content (no paths that change between machines)."""
        d = {k: v for k, v in dataclasses.asdict(self).items() if k not in ("source", "render")}
        d.update({k: getattr(self.render, k) for k in RENDER_KEYS})
        # variant stays: llvm and scalar frames differ in noise, so a resume must not mix them
        # (generate() resolves "automatic" to the variant it runs before fingerprinting)
        d.pop("window")
        if d.pop("relight"):   # absent when off, so older datasets still resume
            d["relight"] = True
        if not d["cull"]:   # absent when off: datasets made before the key still resume
            d.pop("cull")
        if self.window is not None:   # changes every file; absent without one, so older datasets still resume
            d["window"] = self.window.to_json()
        if d["denoise"] == "none":    # likewise: datasets made before the option resume
            d.pop("denoise")
        if d["rig"] and d["rig"] not in RIG_PRESETS:
            d["rig"] = {"file": Path(d["rig"]).name, "sha256": file_sha256(d["rig"])}
        maps = []
        for m in d["maps"]:
            if m["scene"]:
                m["scene"] = {"file": Path(m["scene"]).name, "sha256": file_sha256(m["scene"])}
            m["vary"] = {k: list(v) for k, v in m["vary"].items()}
            maps.append(m)
        d["maps"] = maps
        return d

    def fingerprint(self) -> str:
        return hashlib.sha256(json.dumps(self.to_json(), sort_keys=True).encode()).hexdigest()[:16]


def load_config(path: str | Path, *, overrides: dict | None = None) -> DatasetConfig:
    """Read and fully validate a dataset config; ``overrides`` replace top-level keys (CLI flags)."""
    path = Path(path)
    data = read_toml(path, "config")
    data.update({k: v for k, v in (overrides or {}).items() if v is not None})
    try:
        return parse_config(data, path.resolve().parent, str(path))
    except LedsimError as exc:
        if exc.source:
            raise
        raise LedsimError(str(exc), source=str(path)) from None


def parse_config(data: dict, base: Path, source: str = "") -> DatasetConfig:
    top = Table(data, "", _TOP_KEYS)
    seed, frames_per_map = top.integer("seed", 0, 0), top.integer("frames_per_map", 1, 0)
    spp, max_depth = top.integer("spp", 16, 1), top.integer("max_depth", 3, 1)
    ego_spp = top.integer("ego_spp", None, 1) if top.get("ego_spp") is not None else None
    ambient, name = top.number("ambient_lux", 0.5, minimum=0), top.string("name", "ledsim")
    rig_ref = _rig_ref(top, base)
    rig = Rig.load(rig_ref)
    width, height = top.integer("width", rig.camera.width, 1), top.integer("height", rig.camera.height, 1)
    render = RenderSettings(spp=spp, max_depth=max_depth, ambient_lux=ambient,
                            variant=top.string("variant", what="a Mitsuba variant name"),
                            window=_window(top.get("window"), width, height),
                            sampler=top.get("sampler", DEFAULT_SAMPLER), light_groups=top.boolean("light_groups", True),
                            ego_spp=ego_spp, denoise=top.string("denoise", "none"),
                            relight=top.boolean("relight", False),
                            share_kernels=top.boolean("share_kernels", True))
    module_name = top.string("module", what="an HD-module preset name")
    module = module_preset(module_name or rig.hd_module.preset or "nsdd")
    ills = _illuminations(top.get("illuminations", DEFAULT_ILLUMINATIONS), rig, module)
    _check_scene_lights(ills, render.light_groups)
    return DatasetConfig(name, seed, width, height, rig_ref, module_name, ills,
                         _maps(top.get("maps"), base, frames_per_map), render, source, top.boolean("cull", False))


def _rig_ref(top: Table, base: Path) -> str | None:
    """``rig``: a preset name as it is, a file resolved against the config's folder."""
    rig_ref = top.get("rig")
    if rig_ref is None:
        return None
    if not isinstance(rig_ref, str) or not rig_ref:
        raise LedsimError(f"rig must be a preset name ({', '.join(RIG_PRESETS)}) or a TOML file, got {rig_ref!r}")
    return rig_ref if rig_ref in RIG_PRESETS else str((base / rig_ref).resolve())


def _illuminations(ills, rig, module) -> dict:
    """``[illuminations]`` folder = spec, each spec parsed and checked against the rig and module."""
    if not isinstance(ills, dict) or not ills:
        raise LedsimError("[illuminations] must be a table of folder = \"spec\" (e.g. HB = \"hb\")")
    seen_specs = {}
    for folder, spec in ills.items():
        if not _NAME.fullmatch(folder):
            raise LedsimError(f"[illuminations] folder name {folder!r} is not a plain file name")
        if not isinstance(spec, str):
            raise LedsimError(f"[illuminations].{folder} must be an illumination spec string, got {spec!r}")
        ill = parse_illumination(spec)
        if ill.pattern is not None:
            try:
                pattern_matrix(ill.pattern, module)
            except LedsimError as exc:
                raise LedsimError(f"[illuminations].{folder}: {exc}") from None
        for prefix in ill.lamps:
            if not any(n.startswith(prefix) for n in rig.lamps):
                raise LedsimError(f"[illuminations].{folder} = {spec!r} needs {prefix} lamps, which rig "
                                  f"{rig.name!r} does not have")
        if spec in seen_specs:
            raise LedsimError(f"[illuminations]: {folder} and {seen_specs[spec]} are the same illumination {spec!r}")
        seen_specs[spec] = folder
    return dict(ills)


def _check_scene_lights(ills: dict, light_groups: bool) -> None:
    """A ``scene-lights`` folder is the very image the other illuminations were summed from: it
    exists only with light groups (one pass would render it again, with other samples)."""
    folder = next((f for f, spec in ills.items() if spec == SCENE_LIGHTS), None)
    if folder is not None and not light_groups:
        raise LedsimError(f"[illuminations].{folder} = {SCENE_LIGHTS!r} is the shared scene-lights image of "
                          f"light groups: it needs light_groups = true")


def _maps(raw_maps, base: Path, frames_per_map: int) -> tuple[MapConfig, ...]:
    """The ``[[maps]]`` tables, checked, in split order then by name."""
    if not isinstance(raw_maps, list) or not raw_maps or not all(isinstance(m, dict) for m in raw_maps):
        raise LedsimError("the config needs at least one [[maps]] table")
    maps, names = [], set()
    for i, m in enumerate(raw_maps):
        mc = _map(Table(m, f"maps[{i}]", _MAP_KEYS), base, frames_per_map)
        if (mc.split, mc.name) in names:
            raise LedsimError(f"map {mc.name!r} appears twice in split {mc.split}")
        names.add((mc.split, mc.name))
        maps.append(mc)
    return tuple(sorted(maps, key=lambda m: (SPLITS.index(m.split), m.name)))


def _map(t: Table, base: Path, frames_per_map: int) -> MapConfig:
    mname = t.get("name", t.get("map"))
    if not isinstance(mname, str) or not _NAME.fullmatch(mname):
        raise LedsimError(f"{t.name('name')} must be a plain folder name, got {mname!r}")
    t.where = f"maps[{mname}]"
    split = t.get("split")
    if split not in SPLITS:
        raise LedsimError(f"{t.name('split')} must be one of {', '.join(SPLITS)}, got {split!r}")
    frames = t.integer("frames", frames_per_map, 0)
    if ("map" in t.data) == ("scene" in t.data):
        raise LedsimError(f"{t.where} needs exactly one of map = \"<procedural map>\" or scene = \"file.xml\"")
    procedural = scene = None
    if "map" in t.data:
        procedural = t.get("map")
        if procedural not in MAP_NAMES:
            raise LedsimError(f"{t.name('map')}: unknown map {procedural!r} (known: {', '.join(MAP_NAMES)})")
    else:
        scene_path = (base / t.string("scene", what="a file name")).resolve()
        if not scene_path.is_file():
            raise LedsimError(f"{t.name('scene')}: file not found: {scene_path}")
        scene = str(scene_path)
    params, vary = _params(t), _vary(t)
    if (params or vary) and procedural:
        raise LedsimError(f"{t.where}: params / vary apply to fixed XML scenes only")
    return MapConfig(mname, split, frames, procedural, scene, params, vary)


def _params(t: Table) -> dict:
    params = t.get("params", {})
    if not isinstance(params, dict) or not all(isinstance(v, (str, int, float)) and not isinstance(v, bool)
                                               for v in params.values()):
        raise LedsimError(f"{t.name('params')} must be a table of name = number or string")
    return dict(params)


def _vary(t: Table) -> dict:
    vary = t.get("vary", {})
    if not isinstance(vary, dict):
        raise LedsimError(f"{t.name('vary')} must be a table of name = [low, high]")
    for k, v in vary.items():
        if not (isinstance(v, list) and len(v) == 2 and all(isinstance(x, (int, float)) and not isinstance(x, bool)
                                                          for x in v) and v[0] <= v[1]):
            raise LedsimError(f"{t.name('vary')}.{k} must be [low, high] with low <= high, got {v!r}")
    return {k: (float(v[0]), float(v[1])) for k, v in vary.items()}


def _window(table, width: int, height: int):
    """``[window]`` -> a checked Window of the width x height frame (defaults: the paper's 640 -> 320)."""
    if table is None:
        return None
    if not isinstance(table, dict) or set(table) - {"crop", "size"}:
        raise LedsimError("[window] must be a table with crop = <pixels> and size = <pixels> (e.g. crop = 640, size = 320)")
    return Window.make(table.get("crop", 640), table.get("size", 320), width, height)


def build_rig(cfg: DatasetConfig):
    """The rig with the config's image size and HD-module preset."""
    rig = Rig.load(cfg.rig).with_camera(width=cfg.width, height=cfg.height)
    if cfg.module and cfg.module != rig.hd_module.preset:
        rig = rig.with_module(module_preset(cfg.module))
    return rig


def frame_seed(seed: int, map_name: str, index: int) -> int:
    """Seed of one frame, from (dataset seed, map, index) alone: 31 bits (Mitsuba's seed is a uint32)."""
    digest = hashlib.sha256(f"ledsim-dataset/{seed}/{map_name}/{index}".encode()).digest()
    return int.from_bytes(digest[:4], "little") & 0x7FFFFFFF

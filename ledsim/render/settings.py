"""What a render is asked for and the rules every pass keeps: the settings, the seed of the ego
images, which lamps an illumination lights and the emitters' naming. Plain data and small functions, imported by the
renderer and by the integrators and writers it calls, so none of them imports the renderer.
"""
from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field

from ..errors import LedsimError
from ..headlight import Illumination, module_preset, pattern_matrix
from ..rig import HD_MODULE, Rig
from ..sampling import DEFAULT_SAMPLER, check_sampler, effective_spp
from .denoise import check_mode

EMITTER_PREFIX = "ledsim_"

EGO_SPP_FRACTION = 0.25       # default ego spp per lamp / scene-lights spp


@dataclass(frozen=True)
class RenderSettings:
    spp: int = 16                 # scene lights (or one pass); rounded to what the sampler takes
    seed: int = 0
    max_depth: int = 3            # direct light + one indirect bounce
    ambient_lux: float = 0.0      # horizontal illuminance of a uniform sky (skipped if the scene has one)
    variant: str | None = None    # None: automatic (cuda > llvm > scalar)
    beam_step_deg: float = 0.1    # angular resolution of low/high-beam projector textures
    window: object = None         # a render.window.Window: only the trainer's crop, at its size
    sampler: str = DEFAULT_SAMPLER  # sampling.py; spp is rounded to what it takes
    light_groups: bool = True     # scene lights once per frame + ego lamps per illumination
    ego_spp: int | None = None    # ego-lamp images: samples per pixel per lit lamp (None: spp / 4)
    denoise: str = "none"         # "scene-lights": OIDN on the scene's own lights only (render/denoise.py)
    relight: bool = False         # pattern images composed from one trace of the module (render/relight.py)
    joint_ego: bool = True        # every illumination's ego lamps in one trace (render/ego_pass.py; JIT variants)
    # pad a description to its kernel structure (render/structure.py; JIT variants). Off here: one
    # render has no later frame to share with; a dataset's frames do (its share_kernels key)
    share_kernels: bool = False

    def __post_init__(self):
        # the one place the settings' rules are checked: ledsim render, ledsim.api and a dataset
        # config all build RenderSettings, so none of them can ask for a render that breaks one
        check_sampler(self.sampler)
        object.__setattr__(self, "denoise", check_mode(self.denoise))
        if self.relight and not self.light_groups:
            raise needs_light_groups("relight (the HD module's light composed on the scene lights)")
        if self.denoise != "none" and not self.light_groups:
            raise needs_light_groups(f"denoise {self.denoise!r} (it denoises the scene-lights image)")

    def samples(self, spp: int, at_least: bool = False) -> int:
        """``spp`` as this sampler takes it (``sampling.effective_spp``): the one place a count is
        rounded, so every pass renders, and the record states, the count Mitsuba really draws."""
        return effective_spp(self.sampler, spp, at_least)

    @property
    def scene_spp(self) -> int:
        return self.samples(self.spp)

    def lamp_spp(self, lamps_on: int = 1) -> int:
        """spp of an ego-lamp image with ``lamps_on`` lamps lit: ``ego_spp`` for each, so every lamp
        gets as many light samples as the HD module does alone (next-event estimation picks one
        lamp per sample: at the pattern's count the high beam was the noisier, docs/render.md). A
        frame's joint traces (render/ego_pass.py) all run at the count of its illumination with the
        most lamps (``SceneRenderer.frame_ego_spp``)."""
        return self.samples(self.ego_spp_per_lamp * max(int(lamps_on), 1), at_least=True)

    @property
    def ego_spp_per_lamp(self) -> int:
        # spp / 4: the lowest whole-image error of the ratios bench_quality.py tried (1/8, 1/4, 1/1)
        return self.ego_spp or max(1, round(self.spp * EGO_SPP_FRACTION))


def needs_light_groups(what: str) -> LedsimError:
    """The error of an option that works on the shared scene-lights image when light groups are off."""
    return LedsimError(f"{what} needs light groups: drop --no-light-groups (in a dataset config: "
                       f"light_groups = true)")


def ego_seed(seed: int) -> int:
    """Seed of the ego-lamp images of a frame rendered with ``seed`` (see the module doc)."""
    return (int(seed) ^ (1 << 31)) & 0xFFFFFFFF


def check_illumination(rig: Rig, illumination: Illumination, module=None) -> None:
    """Fail before any rendering if the rig cannot show this illumination."""
    for prefix in illumination.lamps:
        if not any(name.startswith(prefix) for name in rig.lamps):
            raise LedsimError(f"illumination {illumination.spec!r} needs {prefix} lamps, which the rig does "
                              f"not have (rig lamps: {', '.join(rig.lamps) or 'none'})")
    if illumination.pattern is not None:
        pattern_matrix(illumination.pattern, module or module_preset(rig.hd_module.preset or "nsdd"))


@dataclass
class RenderStats:
    load_s: float = 0.0
    ground_truth_s: float = 0.0
    render_s: dict = field(default_factory=dict)     # illumination -> seconds in mi.render
    setup_s: dict = field(default_factory=dict)      # illumination -> seconds building lamp textures
    scene_lights_s: float = 0.0                      # the shared scene-lights image (light groups)

    def snapshot(self) -> "RenderStats":
        """A copy that later renders do not change (for a RenderRecord)."""
        return dataclasses.replace(self, render_s=dict(self.render_s), setup_s=dict(self.setup_s))


def lit_lamps(rig, illumination) -> list[str]:
    """The ego lamps the illumination lights, HD module first (the renderer's lamp names)."""
    return ([HD_MODULE] if illumination.pattern is not None else []) + \
        [name for name in rig.lamps if name.startswith(illumination.lamps)]

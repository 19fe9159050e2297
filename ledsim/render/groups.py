"""Light groups: the scene's own lights and the ego rig's lamps, switched on one loaded scene.

Light transport is linear in the emitters, so an image under every light equals the sum of an
image under the scene's lights (sky / ambient, fill, street lights, other vehicles, glowing
lenses and windows) and one under the ego lamps alone. The scene's image does not depend on the
illumination: ``SceneRenderer`` renders it once per frame and adds each illumination's ego image,
rendered at its own sample count. Switching a group only writes emitter scales / radiances and
sampling weights through ``mi.traverse``: no reload, and the render kernel is reused.

A scene emitter is switched off by zeroing its ``scale`` (projector, spot, envmap, ...) or, for
emitters without one (area lights, ``constant``), its ``radiance.value``; zeroing the sampling
weight alone would not do: an area light or the sky hit by a BSDF-sampled ray still shines.
"""
from __future__ import annotations

from ..errors import LedsimError

STRENGTH_KEYS = ("scale", "radiance.value", "intensity.value", "irradiance.value")


def _only_light_sampled(mi, emitter) -> bool:
    delta = mi.EmitterFlags.DeltaPosition | mi.EmitterFlags.DeltaDirection
    return bool(int(emitter.flags()) & int(delta))


class LightGroups:
    def __init__(self, params, ego_prefixes: list[str]):
        """``params``: the scene's mi.traverse; ``ego_prefixes``: parameter prefixes of the ego lamps."""
        import mitsuba as mi   # heavy and variant-bound: loaded only where a render runs

        self.params = params
        self.ego = list(ego_prefixes)
        emitters = [k[:-len("sampling_weight")] for k in params.keys()
                    if k.endswith(".sampling_weight") and isinstance(params.properties[k][2], mi.Emitter)]
        self.scene: dict[str, tuple[str, object, float]] = {}   # prefix -> (strength key, value, weight)
        for pre in emitters:
            if pre in self.ego:
                continue
            key = next((pre + s for s in STRENGTH_KEYS if pre + s in params.keys()), None)
            emitter = params.properties[pre + "sampling_weight"][2]
            if key is None and not _only_light_sampled(mi, emitter):
                raise LedsimError(f"light groups cannot switch the scene emitter {pre[:-1]!r} off (it has none of "
                                  f"{', '.join(STRENGTH_KEYS)}); render with light groups off")
            # A delta emitter (point, spot, directional, the hidden fill) is reached by light
            # sampling only: a sampling weight of 0 switches it off, strength or not.
            value = None if key is None else params[key]
            self.scene[pre] = (key, None if key is None else type(value)(value), float(params[pre + "sampling_weight"]))
        self.has_scene_lights = any(w > 0 for _k, _v, w in self.scene.values())

    def _scene_lights(self, on: bool) -> None:
        for pre, (key, value, weight) in self.scene.items():
            if key is not None:
                self.params[key] = type(value)(value) if on else type(value)(0.0)
            self.params[pre + "sampling_weight"] = weight if on else 0.0

    def scene_only(self) -> None:
        """The scene's lights as loaded, every ego lamp off (no light samples spent on them; in a
        scene without lights of its own they keep weight 1: Mitsuba refuses an all-zero emitter
        distribution, and a dark lamp adds nothing)."""
        self._scene_lights(True)
        for pre in self.ego:
            self.params[pre + "scale"] = 0.0
            self.params[pre + "sampling_weight"] = 0.0 if self.has_scene_lights else 1.0
        self.params.update()

    def ego_only(self, lamps: dict[str, tuple[float, float]]) -> None:
        """Scene lights off; ``lamps``: ego prefix -> (scale, sampling weight), missing ones off."""
        if not any(w > 0 for _s, w in lamps.values()):
            raise LedsimError("an ego-lamp image needs at least one lamp on")
        self._scene_lights(False)
        for pre in self.ego:
            scale, weight = lamps.get(pre, (0.0, 0.0))
            self.params[pre + "scale"] = scale
            self.params[pre + "sampling_weight"] = weight
        self.params.update()

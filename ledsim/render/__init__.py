"""Mitsuba 3 rendering of scenes lit by the ego rig, in physical units (1 unit = 1 cd/m^2)."""
from .renderer import RenderSettings, RigLamps, SceneRenderer

__all__ = ["RenderSettings", "RigLamps", "SceneRenderer"]

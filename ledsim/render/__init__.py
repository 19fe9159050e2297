"""Mitsuba 3 rendering of scenes lit by the ego rig, in physical units (1 unit = 1 cd/m^2)."""
from .record import RenderRecord
from .renderer import RenderSettings, RigLamps, SceneRenderer

__all__ = ["RenderRecord", "RenderSettings", "RigLamps", "SceneRenderer"]

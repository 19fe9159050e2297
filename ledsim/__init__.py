"""ledsim: physically based HD-headlight simulator and night-driving dataset generator.

Data flows one way: rig + scene -> render -> annotations -> writer -> dataset.
Units are physical throughout: candela for lamp intensity, lux for illuminance,
cd/m^2 for rendered radiance (1 render unit = 1 cd/m^2), metres for lengths,
degrees for photometric angles.

    import ledsim
    r = ledsim.render_scene("scenes/wall.xml", ["checker0.5", "hb"], width=160, height=90, spp=4)
"""
from .api import Render, render_scene   # the Python entry point (docs/scenes.md)
from .versions import LEDSIM_VERSION as __version__

__all__ = ["Render", "render_scene", "__version__"]

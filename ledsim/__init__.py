"""ledsim: physically based HD-headlight simulator and night-driving dataset generator.

Data flows one way: rig + scene -> render -> annotations -> writer -> dataset.
Units are physical throughout: candela for lamp intensity, lux for illuminance,
cd/m^2 for rendered radiance (1 render unit = 1 cd/m^2), metres for lengths,
degrees for photometric angles.
"""
__version__ = "0.1.0"

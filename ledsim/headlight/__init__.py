"""The HD matrix headlight: module presets, patterns, lens model and emitted intensity (cd)."""
from .module import HDModule, MODULE_PRESETS, module_preset
from .lens import LensModel
from .patterns import Illumination, PATTERNS, parse_illumination, pattern_matrix, register_pattern
from .emission import HeadlightEmission, emitted_intensity

__all__ = [
    "HDModule", "MODULE_PRESETS", "module_preset", "LensModel", "Illumination", "PATTERNS",
    "parse_illumination", "pattern_matrix", "register_pattern", "HeadlightEmission", "emitted_intensity",
]

"""Night-plausible materials as Mitsuba XML BSDFs (linear sRGB reflectances, documented).

All BSDFs are wrapped in ``twosided`` so triangle winding never turns a face black.
Glass is approximated cheaply (dark smooth ``plastic``: a specular coat over a near-black
base), never a ``dielectric`` that would need many bounces. Retro-reflective sign sheeting
cannot be expressed with Mitsuba's stock BSDFs; signs use a bright diffuse base (rho up to 0.85)
under a smooth clear coat, which approximates their look under headlamps but not the
100-1000x on-axis gain of real sheeting (see docs/scenes.md).
"""
from __future__ import annotations

import colorsys

from .spec import fmt, rounded

# name: (kind, params) ; reflectances are linear RGB
MATERIALS: dict[str, tuple[str, dict]] = {
    "asphalt":        ("diffuse", {"reflectance": (0.10, 0.10, 0.10)}),
    "asphalt_light":  ("diffuse", {"reflectance": (0.14, 0.14, 0.135)}),
    "asphalt_dark":   ("diffuse", {"reflectance": (0.07, 0.07, 0.07)}),
    # wet road: darker base, glossy coat (mirror-like streaks of lamps)
    "asphalt_wet":    ("roughplastic", {"diffuse_reflectance": (0.05, 0.05, 0.05), "alpha": 0.03}),
    "lane_paint":     ("diffuse", {"reflectance": (0.62, 0.62, 0.60)}),
    "lane_paint_yellow": ("diffuse", {"reflectance": (0.60, 0.45, 0.08)}),
    "concrete":       ("diffuse", {"reflectance": (0.28, 0.27, 0.25)}),
    "curb_stone":     ("diffuse", {"reflectance": (0.33, 0.33, 0.32)}),
    "paving":         ("diffuse", {"reflectance": (0.22, 0.20, 0.18)}),
    "cobble":         ("diffuse", {"reflectance": (0.16, 0.14, 0.12)}),
    "grass":          ("diffuse", {"reflectance": (0.06, 0.11, 0.04)}),
    "gravel":         ("diffuse", {"reflectance": (0.18, 0.17, 0.15)}),
    "soil":           ("diffuse", {"reflectance": (0.10, 0.08, 0.06)}),
    "foliage":        ("diffuse", {"reflectance": (0.05, 0.10, 0.035)}),
    "foliage_dark":   ("diffuse", {"reflectance": (0.035, 0.07, 0.03)}),
    "bark":           ("diffuse", {"reflectance": (0.10, 0.07, 0.05)}),
    "window_glass":   ("plastic", {"diffuse_reflectance": (0.015, 0.017, 0.02), "int_ior": 1.5}),
    "lit_window":     ("diffuse", {"reflectance": (0.30, 0.26, 0.20)}),   # curtains behind the pane
    "roof_tiles":     ("diffuse", {"reflectance": (0.20, 0.08, 0.05)}),
    "roof_dark":      ("diffuse", {"reflectance": (0.08, 0.08, 0.09)}),
    "metal_pole":     ("roughplastic", {"diffuse_reflectance": (0.25, 0.26, 0.27), "alpha": 0.3}),
    "galvanised":     ("roughconductor", {"material": "Al", "alpha": 0.35}),
    "wood":           ("diffuse", {"reflectance": (0.20, 0.13, 0.08)}),
    "fence_dark":     ("diffuse", {"reflectance": (0.08, 0.09, 0.08)}),
    "car_glass":      ("plastic", {"diffuse_reflectance": (0.01, 0.012, 0.015), "int_ior": 1.5}),
    "tyre":           ("diffuse", {"reflectance": (0.03, 0.03, 0.03)}),
    "chrome_trim":    ("roughconductor", {"material": "Cr", "alpha": 0.15}),
    "lamp_lens":      ("plastic", {"diffuse_reflectance": (0.70, 0.70, 0.70), "int_ior": 1.5}),
    "tail_lens":      ("plastic", {"diffuse_reflectance": (0.45, 0.02, 0.02), "int_ior": 1.5}),
    "amber_lens":     ("plastic", {"diffuse_reflectance": (0.60, 0.30, 0.02), "int_ior": 1.5}),
    "signal_off":     ("plastic", {"diffuse_reflectance": (0.03, 0.03, 0.03), "int_ior": 1.5}),
    "housing_dark":   ("roughplastic", {"diffuse_reflectance": (0.04, 0.04, 0.04), "alpha": 0.3}),
    "luminaire":      ("plastic", {"diffuse_reflectance": (0.75, 0.72, 0.65), "int_ior": 1.5}),
    # sign sheeting (retro-reflection approximated, see module doc)
    "sign_white":     ("plastic", {"diffuse_reflectance": (0.85, 0.85, 0.85), "int_ior": 1.5}),
    "sign_red":       ("plastic", {"diffuse_reflectance": (0.70, 0.04, 0.04), "int_ior": 1.5}),
    "sign_blue":      ("plastic", {"diffuse_reflectance": (0.03, 0.12, 0.60), "int_ior": 1.5}),
    "sign_yellow":    ("plastic", {"diffuse_reflectance": (0.85, 0.65, 0.03), "int_ior": 1.5}),
    "sign_green":     ("plastic", {"diffuse_reflectance": (0.03, 0.40, 0.12), "int_ior": 1.5}),
    "sign_back":      ("diffuse", {"reflectance": (0.30, 0.30, 0.30)}),
    "clothing_dark":  ("diffuse", {"reflectance": (0.04, 0.04, 0.05)}),
    "skin":           ("diffuse", {"reflectance": (0.45, 0.30, 0.22)}),
    "hi_vis":         ("diffuse", {"reflectance": (0.80, 0.75, 0.05)}),
    "user_default":   ("roughplastic", {"diffuse_reflectance": (0.30, 0.30, 0.30), "alpha": 0.2}),
}
NAMED_MATERIALS = tuple(MATERIALS)   # the ones above; paint() and matte() register the rest

FACADE_COLOURS = [(0.42, 0.38, 0.32), (0.30, 0.28, 0.26), (0.50, 0.44, 0.34), (0.22, 0.22, 0.24),
                  (0.38, 0.22, 0.16), (0.55, 0.52, 0.45), (0.35, 0.33, 0.30), (0.18, 0.17, 0.16),
                  (0.48, 0.36, 0.24), (0.26, 0.30, 0.34)]
OLD_TOWN_COLOURS = [(0.62, 0.50, 0.30), (0.58, 0.36, 0.24), (0.55, 0.55, 0.45), (0.45, 0.52, 0.50),
                    (0.64, 0.58, 0.42), (0.50, 0.30, 0.26), (0.60, 0.48, 0.40)]
CAR_COLOURS = [(0.80, 0.80, 0.80), (0.02, 0.02, 0.02), (0.25, 0.25, 0.26), (0.55, 0.56, 0.58),
               (0.45, 0.03, 0.03), (0.03, 0.08, 0.30), (0.05, 0.15, 0.07), (0.60, 0.45, 0.15),
               (0.70, 0.70, 0.65), (0.12, 0.12, 0.14)]
CARGO_COLOURS = [(0.75, 0.75, 0.72), (0.30, 0.32, 0.35), (0.50, 0.10, 0.08), (0.10, 0.20, 0.40)]
BUS_COLOURS = [(0.80, 0.78, 0.70), (0.65, 0.10, 0.08), (0.10, 0.30, 0.55), (0.20, 0.45, 0.20)]
HELMET_COLOUR = (0.05, 0.05, 0.06)
CLOTHING_COLOURS = [(0.04, 0.04, 0.05), (0.10, 0.10, 0.12), (0.05, 0.07, 0.20), (0.30, 0.05, 0.05),
                    (0.35, 0.35, 0.33), (0.20, 0.14, 0.08), (0.70, 0.70, 0.68), (0.08, 0.20, 0.10)]


def _quantized(rgb):
    """Colours are quantized to 1/255 so that a material's name fully determines its values."""
    q = [min(max(int(round(float(c) * 255)), 0), 255) for c in rgb]
    return "".join(f"{c:02x}" for c in q), tuple(c / 255 for c in q)


def paint(rgb) -> str:
    """Name of a glossy car-paint material of this colour (registered on first use)."""
    code, value = _quantized(rgb)
    name = "paint_" + code
    MATERIALS.setdefault(name, ("roughplastic", {"diffuse_reflectance": value, "alpha": 0.08, "int_ior": 1.5}))
    return name


def matte(rgb, prefix="matte") -> str:
    code, value = _quantized(rgb)
    name = prefix + "_" + code
    MATERIALS.setdefault(name, ("diffuse", {"reflectance": value}))
    return name


def jitter(rgb, rng, amount=0.08):
    """A palette colour made lighter or darker by one of three fixed steps.

    Few distinct colours on purpose: every distinct BSDF is one more virtual-call target in
    Mitsuba's LLVM/CUDA kernels (render time grows ~linearly with the number of materials)."""
    return jitter_steps(rgb, amount)[int(rng.integers(3))]


def jitter_steps(rgb, amount=0.08) -> list[tuple]:
    """The three colours :func:`jitter` picks from (darker, as is, lighter)."""
    h, l, s = colorsys.rgb_to_hls(*rgb)
    return [colorsys.hls_to_rgb(h, min(max(l * (1 + step), 0.01), 0.9), s) for step in (-2 * amount, 0.0, 2 * amount)]


def procedural_materials() -> list[str]:
    """Every material a procedural map can draw (maps.py, assets.py: the palettes, each jittered
    or as is), registered, in one fixed order: a renderer that makes them all before its first
    frame meets no new BSDF later (render/structure.py). A user asset's paint is not among them."""
    def jittered(colours):
        return [c for rgb in colours for c in (rgb, *jitter_steps(rgb))]

    names = list(NAMED_MATERIALS) + [paint(c) for c in jittered(CAR_COLOURS) + BUS_COLOURS]
    names += [matte(c, "facade") for c in FACADE_COLOURS + jittered(OLD_TOWN_COLOURS)]
    names += [matte(c, "wall") for c in jittered(OLD_TOWN_COLOURS)]
    names += [matte(c, "cargo") for c in CARGO_COLOURS] + [matte(c, "cloth") for c in CLOTHING_COLOURS]
    return list(dict.fromkeys(names + [matte(HELMET_COLOUR, "helmet")]))


def bsdf_dict(name: str) -> dict:
    """Material ``name`` as a ``mi.load_dict`` entry, its values rounded as the exported XML writes
    them (ledsim.scenes.spec): both load to the same BSDF."""
    kind, p = MATERIALS[name]
    inner: dict = {"type": kind}
    for key, value in p.items():
        if isinstance(value, tuple):
            inner[key] = {"type": "rgb", "value": [float(x) for x in rounded(value)]}
        else:
            inner[key] = value if isinstance(value, str) else rounded(value)
    if kind in ("plastic", "roughplastic"):
        inner["nonlinear"] = False
    return {"type": "twosided", "bsdf": inner}


def bsdf_xml(name: str) -> str:
    """The same material as an XML element (id ``mat_<name>``)."""
    inner = []
    for key, value in bsdf_dict(name)["bsdf"].items():
        if key == "type":
            continue
        if isinstance(value, dict):
            inner.append(f'<rgb name="{key}" value="{fmt(value["value"])}"/>')
        elif isinstance(value, bool):
            inner.append(f'<boolean name="{key}" value="{str(value).lower()}"/>')
        elif isinstance(value, str):
            inner.append(f'<string name="{key}" value="{value}"/>')
        else:
            inner.append(f'<float name="{key}" value="{fmt([value])}"/>')
    body = "\n            ".join(inner)
    return (f'    <bsdf type="twosided" id="mat_{name}">\n'
            f'        <bsdf type="{MATERIALS[name][0]}">\n            {body}\n        </bsdf>\n'
            f'    </bsdf>')

"""Lamps as Mitsuba ``projector`` emitters, in candela.

Mitsuba's projector is a delta-position light with hard shadows whose texture spans a pinhole
(tan-space) frustum: texel (u, v) shoots along the local direction (tx, ty, 1) with
tx = tan(fov_x/2) * (1 - 2u) (local +x is the lamp's left), ty = tan(fov_y/2) * (1 - 2v)
(local +y is up) and tan(fov_y/2) = tan(fov_x/2) * rows / cols. It emits
I = pi * scale * T(u, v) / cos^3(theta). With scale = 1/pi and T = I_cd * cos^3(theta) the texels
are candela, and a white Lambertian surface shows L = rho * E / pi in cd/m^2 (verified to 0.01 % in
tests/test_render_physics.py). Every lamp in ledsim, and every lamp an exported scene carries, is
one of these, so scenes load in plain Mitsuba.

Lamp axes follow the automotive type-A convention (H > 0 right, V > 0 up); a projector's
local frame is (x = left, y = up, z = forward), the same as a Mitsuba camera's.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

PROJECTOR_SCALE = 1.0 / np.pi
MAX_HALF_ANGLE_DEG = 80.0  # a pinhole frustum cannot reach 90 deg; headlamp light beyond is negligible


@dataclass
class ProjectorTexture:
    texels: np.ndarray   # (rows, cols, 3) float32: I_rgb(direction) * cos^3(theta), candela
    fov_x_deg: float     # horizontal field of view of the frustum

    @property
    def shape(self):
        return self.texels.shape[:2]


def texel_directions(half_h_deg: float, half_v_deg: float, step_deg: float):
    """Frustum covering |H| <= half_h, |V| <= half_v (type A), texels ~step_deg apart near the axis.

    Returns (H, V, cos_theta) per texel centre and fov_x in degrees.
    """
    half_h = min(half_h_deg, MAX_HALF_ANGLE_DEG)
    half_v = min(half_v_deg, MAX_HALF_ANGLE_DEG)
    tx_max = np.tan(np.radians(half_h))
    ty_max = min(np.tan(np.radians(half_v)) / np.cos(np.radians(half_h)), np.tan(np.radians(MAX_HALF_ANGLE_DEG)))
    dt = np.tan(np.radians(step_deg))
    cols = int(np.ceil(2 * tx_max / dt))
    rows = max(int(np.ceil(cols * ty_max / tx_max)), 1)
    ty_max = tx_max * rows / cols  # the projector fixes the aspect from the texture shape
    u = (np.arange(cols) + 0.5) / cols
    v = (np.arange(rows) + 0.5) / rows
    tx = tx_max * (1 - 2 * u)[None, :]    # local +x = left
    ty = ty_max * (1 - 2 * v)[:, None]    # local +y = up
    tx, ty = np.broadcast_arrays(tx, ty)
    h = np.degrees(np.arctan(-tx))                           # H > 0 to the right
    vv = np.degrees(np.arctan2(ty, np.sqrt(1 + tx**2)))
    cos_theta = 1.0 / np.sqrt(1 + tx**2 + ty**2)
    return h, vv, cos_theta, 2 * half_h


def sampled_texture(intensity_rgb: np.ndarray, cos_theta: np.ndarray, fov_x_deg: float) -> ProjectorTexture:
    """A projector texture from a lamp's (rows, cols, 3) intensity in cd sampled at the (H, V) of
    :func:`texel_directions` (its ``cos_theta`` and ``fov_x_deg`` too). The caller samples its own
    intensity: values flow down to this layer, no function is called back up."""
    texels = np.asarray(intensity_rgb, np.float32) * (cos_theta**3)[..., None].astype(np.float32)
    return ProjectorTexture(np.ascontiguousarray(texels, dtype=np.float32), float(fov_x_deg))


def beam_extent_deg(photometry, fraction: float = 1e-3, margin_deg: float = 2.0) -> tuple[float, float]:
    """Half-angles (H, V) that hold every direction where I >= fraction * Imax."""
    box = photometry.beam_extent(fraction)
    if box is None:
        return 10.0, 10.0
    h0, h1, v0, v1 = box
    return (min(max(abs(h0), abs(h1)) + margin_deg, MAX_HALF_ANGLE_DEG),
            min(max(abs(v0), abs(v1)) + margin_deg, MAX_HALF_ANGLE_DEG))


def photometry_texture(photometry, rgb=(1.0, 1.0, 1.0), step_deg: float = 0.1,
                       extent_deg: tuple[float, float] | None = None) -> ProjectorTexture:
    """Projector texture of a forward-looking lamp (headlamp, tail light) from its photometry file.

    For a downward luminaire (street light), aim the projector down and pass a photometry
    wrapper whose intensity_hv looks up the file in that frame.
    """
    half_h, half_v = extent_deg or beam_extent_deg(photometry)
    h, v, cos_theta, fov_x = texel_directions(half_h, half_v, step_deg)
    return sampled_texture(photometry.intensity_hv(h, v)[..., None] * np.asarray(rgb, np.float32), cos_theta, fov_x)


def projector_dict(texture: ProjectorTexture, to_world, *, intensity_scale: float = 1.0) -> dict:
    """A ``load_dict`` entry for the lamp (``to_world`` a mi.ScalarTransform4f)."""
    return {
        "type": "projector",
        "fov": texture.fov_x_deg,
        "scale": PROJECTOR_SCALE * intensity_scale,
        "to_world": to_world,
        "irradiance": texture_dict(texture.texels),
    }


def texture_dict(texels: np.ndarray) -> dict:
    """A projector's texture as a ``load_dict`` entry: raw texels (candela, no colour conversion),
    bilinear, clamped at the frustum's edge (render/relight.py looks textures up with the same)."""
    import mitsuba as mi   # heavy and variant-bound: loaded only where a render runs

    return {"type": "bitmap", "bitmap": mi.Bitmap(np.ascontiguousarray(texels, np.float32)), "raw": True,
            "filter_type": "bilinear", "wrap_mode": "clamp"}


def projector_xml(texture_file: str, fov_x_deg: float, matrix4x4, *, emitter_id: str, intensity_scale: float = 1.0,
                  sampling_weight: float | None = None, indent: str = "") -> str:
    """The same lamp as a Mitsuba XML element (``scenes/export.py`` writes every exported lamp with
    it); the texture lives in an EXR beside the scene, ``indent`` prefixes every line."""
    values = " ".join(f"{x:.9g}" for x in np.asarray(matrix4x4, float).ravel())
    lines = [f'<emitter type="projector" id="{emitter_id}">',
             f'    <float name="fov" value="{fov_x_deg:.9g}"/>',
             f'    <float name="scale" value="{PROJECTOR_SCALE * intensity_scale:.9g}"/>']
    if sampling_weight is not None:   # the share of light samples (Mitsuba's emitter sampling_weight)
        lines.append(f'    <float name="sampling_weight" value="{sampling_weight:.6g}"/>')
    lines += [f'    <transform name="to_world"><matrix value="{values}"/></transform>',
              '    <texture type="bitmap" name="irradiance">',
              f'        <string name="filename" value="{texture_file}"/>',
              '        <boolean name="raw" value="true"/>',
              '        <string name="wrap_mode" value="clamp"/>',
              '    </texture>',
              '</emitter>']
    return "\n".join(indent + line for line in lines)

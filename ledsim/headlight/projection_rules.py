"""Which HD-module pixels of a pattern, mounted on the rig, break the rules for road projections.

The rules (docs/glare.md gives the sources and what could not be read):

* ``road_area`` (ledsim's assumption): a pattern is a projection onto the road, so every pixel
  that is on must point at least ``min_depression_deg`` below the horizon (default 0.57 deg,
  where UN R112 puts a class-B passing beam's cut-off after aiming). On a flat road it then lands
  within d = h / tan(depression) of the lamp, h its mounting height. The GTB proposal to UN R48 /
  R149 on driver-assistance projections (GRE-82-04, ECE/TRANS/WP.29/GRE/2020/4) introduces
  "angular limits for the placement of these projections as well as luminous intensity limits";
  its numbers were not found, so this limit is a parameter.
* ``zone_III`` (UN R112 class B, table in ledsim.photometry.regulation): a pixel whose centre
  direction lies in zone III, in the vehicle's level axes, must not send more than 625 cd.
* ``B50L`` (UN R112 class B): at most 350 cd toward (3.43L, 0.57U), the oncoming driver 50 m ahead.

Directions: a pixel's centre is imaged through the lens (distortion at 550 nm) to an output
direction in the lamp's axes, rotated by the lamp's aim and the camera's pitch into the level
vehicle frame. Intensities: the luminance of ``HeadlightEmission.intensity`` there.
"""
from __future__ import annotations

import numpy as np

from ..photometry.model import dir_to_hv, hv_to_dir, rotation_yaw_pitch
from ..photometry.regulation import B50L_CD, ZONE_III, inside_polygon
from ..spectra import luminance
from .antiglare import pixel_of_direction
from .emission import field_angle_deg

DEFAULT_MIN_DEPRESSION_DEG = 0.57


def _level_rotation(rig) -> np.ndarray:
    """Lamp axes -> level vehicle axes (ISO 8855): the lamp's aim, then the camera's pitch."""
    lamp, cam = rig.hd_module, rig.camera
    return rotation_yaw_pitch(0.0, cam.pitch_deg)[:3, :3] @ rotation_yaw_pitch(lamp.yaw_deg, lamp.pitch_deg)[:3, :3]


def mounting_height_m(rig) -> float:
    cam = rig.camera
    return float(cam.position[2] + (rotation_yaw_pitch(0.0, cam.pitch_deg)[:3, :3] @ np.asarray(rig.hd_module.offset))[2])


def pixel_output_directions(module) -> tuple[np.ndarray, np.ndarray]:
    """(H, V) output directions (lamp axes, deg) of every pixel centre, through the lens at 550 nm."""
    h, v = module.pixel_centres()
    theta = field_angle_deg(h, v)
    scale = np.where(theta > 1e-9, module.lens.distort(theta) / np.maximum(theta, 1e-9), 1.0)
    return h * scale, v * scale


def level_directions(module, rig) -> tuple[np.ndarray, np.ndarray]:
    """(H, V) of every pixel centre's output direction in the level vehicle frame (deg)."""
    ho, vo = pixel_output_directions(module)
    return dir_to_hv(hv_to_dir(ho, vo) @ _level_rotation(rig).T)


def zone_iii_pixels(module, rig) -> np.ndarray:
    """Which pixels' centre directions lie in zone III (bool, rows x cols)."""
    return inside_polygon(ZONE_III.polygon, *level_directions(module, rig))


def check_projection(emission, rig, min_depression_deg: float = DEFAULT_MIN_DEPRESSION_DEG) -> dict:
    """Per-rule violations of a pattern (``emission``) on the rig's HD module; JSON-ready."""
    m = emission.module
    rot = _level_rotation(rig)
    ho, vo = pixel_output_directions(m)
    h_l, v_l = level_directions(m, rig)
    cd = luminance(emission.intensity(ho, vo))
    on = np.asarray(emission.control) > 0
    height = mounting_height_m(rig)
    rules = {}

    def pixels(bad, what):
        rows, cols = np.nonzero(bad)
        worst = None
        if len(rows):
            k = int(np.argmax(cd[rows, cols]))
            worst = {"row": int(rows[k]), "col": int(cols[k]), "intensity_cd": round(float(cd[rows[k], cols[k]]), 1),
                     "vehicle_h_deg": round(float(h_l[rows[k], cols[k]]), 3),
                     "vehicle_v_deg": round(float(v_l[rows[k], cols[k]]), 3)}
        return {"rule": what, "pixels": int(bad.sum()),
                "rows": [int(rows.min()), int(rows.max())] if len(rows) else None,
                "cols": [int(cols.min()), int(cols.max())] if len(rows) else None, "worst": worst}

    reach = height / np.tan(np.radians(min_depression_deg)) if min_depression_deg > 0 else float("inf")
    rules["road_area"] = pixels(on & (v_l > -min_depression_deg),
                                f"pixels that are on point >= {min_depression_deg:g} deg below the horizon "
                                f"(flat road within {reach:.0f} m at mounting height {height:.2f} m; ledsim's assumption)")
    in_zone = zone_iii_pixels(m, rig)
    rules["zone_III"] = pixels(in_zone & (cd > ZONE_III.limit),
                               f"pixels in zone III send <= {ZONE_III.limit:g} cd (UN R112 class B)")
    # B50L: the intensity toward the exact test direction, and the pixel whose light goes there
    b50l_level = hv_to_dir(-3.43, 0.57)
    bh, bv = dir_to_hv(rot.T @ b50l_level)
    b_cd = float(luminance(emission.intensity(np.array([bh]), np.array([bv])))[0])
    bu, bw = pixel_of_direction(m, bh, bv)
    col, row = int(np.floor(bu)), int(np.floor(bw))
    inside = 0 <= col < m.cols and 0 <= row < m.rows
    # outside the field the light there is the lens blur of the nearest pixels: blame the nearest
    col, row = int(np.clip(col, 0, m.cols - 1)), int(np.clip(row, 0, m.rows - 1))
    bad = np.zeros(m.shape, bool)
    bad[row, col] = b_cd > B50L_CD
    rules["B50L"] = {**pixels(bad, f"<= {B50L_CD:g} cd toward 3.43L 0.57U (UN R112 class B)"),
                     "intensity_cd": round(b_cd, 1), "pixel": [row, col], "in_field": inside}
    return {"module": m.name, "mounting_height_m": round(height, 3), "lamp_pitch_deg": rig.hd_module.pitch_deg,
            "lamp_yaw_deg": rig.hd_module.yaw_deg, "camera_pitch_deg": rig.camera.pitch_deg,
            "field_v_deg": [round(float(v_l.min()), 3), round(float(v_l.max()), 3)],
            "rules": rules, "passed": all(r["pixels"] == 0 for r in rules.values())}


#!/usr/bin/env python3
"""Before / after figures of docs/camera.md: one procedural urban frame with an oncoming car under
the high beams, at 0, 1 and 10 lux of ambient, seen three ways: the old uniform sky (clean
encoding), the night sky (clean encoding), the night sky through the prototype rig's camera
(glare + sensor noise + ISP). Plus a crop of the brightest oncoming lamp without / with glare.

    .venv/bin/python docs/make_camera_figures.py [--width 640 --height 360 --spp 16]

Writes docs/figures/camera_sky_sensor.png and docs/figures/camera_glare_crop.png and prints the
sky's median luminance in each night render.
"""
from __future__ import annotations

import argparse
import dataclasses
import gc
import os
import sys
import tempfile
from pathlib import Path

import numpy as np
from PIL import Image, ImageDraw

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))
os.environ.setdefault("DRJIT_LIBLLVM_PATH", "/usr/lib/x86_64-linux-gnu/libLLVM-19.so")

from ledsim.camera.lens_glare import apply_glare  # noqa: E402
from ledsim.camera.sky import split_ambient  # noqa: E402
from ledsim.headlight.patterns import parse_illumination  # noqa: E402
from ledsim.render.outputs import camera_ldr, encode_ldr  # noqa: E402
from ledsim.render.renderer import RenderSettings, SceneRenderer  # noqa: E402
from ledsim.rig import Rig  # noqa: E402
from ledsim.scenes.export import write_frame  # noqa: E402
from ledsim.scenes.frame import generate_frame  # noqa: E402
from ledsim.semantics import CLASS_IDS  # noqa: E402


def _oncoming_m(f) -> float:
    """Distance of the nearest low beam ahead that faces the ego camera (inf if none)."""
    cam, fwd = f.camera_to_world[:3, 3], f.camera_to_world[:3, 2]
    d = [np.linalg.norm(p.matrix[:3, 3] - cam) for p in f.projectors if p.kind == "low_beam"
         and p.matrix[:3, 2] @ (cam - p.matrix[:3, 3]) > 0 and fwd @ (p.matrix[:3, 3] - cam) > 0]
    return min(d, default=np.inf)


def _frame(sky: str):
    for index in range(60):
        f = generate_frame("urban_grid", 5, index, sky=sky)
        if 10 <= _oncoming_m(f) <= 25:
            return f
    raise SystemExit("no frame with an oncoming car 10-25 m ahead")


def _label(img: np.ndarray, text: str) -> np.ndarray:
    im = Image.fromarray(img)
    d = ImageDraw.Draw(im)
    d.rectangle([0, 0, 7 * len(text) + 6, 14], fill=(0, 0, 0))
    d.text((3, 1), text, fill=(255, 255, 255))
    return np.asarray(im)


def main() -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument("--width", type=int, default=640)
    ap.add_argument("--height", type=int, default=360)
    ap.add_argument("--spp", type=int, default=16)
    a = ap.parse_args()
    nsdd = Rig.load("nsdd").with_camera(width=a.width, height=a.height)
    proto = dataclasses.replace(nsdd, sensor=Rig.load("prototype").sensor, glare=Rig.load("prototype").glare)
    white = nsdd.camera.exposure_white_cd_m2
    hb = parse_illumination("hb")
    rows, crops = [], []
    tmp = Path(tempfile.mkdtemp(prefix="camera-fig-"))
    for lux in (0.0, 1.0, 10.0):
        tiles = []
        for sky in ("uniform", "night"):
            f = _frame(sky)
            f = dataclasses.replace(f, ambient_lux=split_ambient(lux, f.sky)[0])
            r = SceneRenderer(write_frame(f, tmp / f"{sky}{lux:g}"), nsdd, RenderSettings(spp=a.spp, seed=1))
            img = r.render(hb)
            if sky == "uniform":
                tiles.append(_label(encode_ldr(img, white), f"{lux:g} lux, uniform sky (old)"))
                del r
                gc.collect()
                continue
            sem = r.ground_truth().semantic
            y = img[..., 1][sem == CLASS_IDS["sky"]]
            print(f"{lux:g} lux: sky zenith {f.sky.zenith_cd_m2:.4g}, horizon {f.sky.horizon_cd_m2:.4g}, "
                  f"rendered sky median {np.median(y):.4g} cd/m^2")
            tiles.append(_label(encode_ldr(img, white), f"{lux:g} lux, night sky"))
            tiles.append(_label(camera_ldr(img, white, proto, (1, "hb"))[0], f"{lux:g} lux, night sky + camera"))
            if lux == 1.0:
                lum = img[..., 1] * (sem == CLASS_IDS["car"])
                cy, cx = np.unravel_index(np.argmax(lum), lum.shape)
                h = a.height // 6
                y0, x0 = max(cy - h, 0), max(cx - 2 * h, 0)
                box = (slice(y0, y0 + 2 * h), slice(x0, x0 + 4 * h))
                glared = apply_glare(img, proto.glare, nsdd.camera.fov_h_deg)
                for pic, text in ((encode_ldr(img, white), "no glare"), (encode_ldr(glared, white), "glare"),
                                  (camera_ldr(img, white, proto, (1, "hb"))[0], "glare + sensor")):
                    crops.append(_label(np.asarray(Image.fromarray(np.ascontiguousarray(pic[box])).resize(
                        (8 * h * 2 // 2, 4 * h), Image.Resampling.NEAREST)), text))
            del r
            gc.collect()
        rows.append(np.concatenate(tiles, axis=1))
    out = REPO / "docs" / "figures"
    Image.fromarray(np.concatenate(rows, axis=0)).save(out / "camera_sky_sensor.png", optimize=True)
    Image.fromarray(np.concatenate(crops, axis=1)).save(out / "camera_glare_crop.png", optimize=True)
    print("wrote", out / "camera_sky_sensor.png", out / "camera_glare_crop.png")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

"""Are the high-beam and pattern inputs equally clean? Fireflies and ROI noise of both, per ego spp.

    python benchmarks/bench_noise.py                       # 3 procedural frames, window 640 -> 160
    python benchmarks/bench_noise.py --ego-spp 4 16 --size 320

Frames: frame 0 of urban_grid, rural and highway, the nsdd rig's camera, the trainer's window.
Each frame is recorded (light groups, joint ego trace, ``--spp`` for the scene lights, each
``--ego-spp`` per lamp) at two seeds. Per illumination (checker0.5, hb), on luminance Y (cd/m^2):

- firefly fraction: pixels whose Y exceeds 10x the median of their 5x5 neighbourhood (and
  1e-4 cd/m^2), of the image as the dataset writes it and of its ego part alone (X - S);
  "noise" fireflies: those of one seed that the other seed does not have (a street light's head
  or a lamp's glint is there at every seed; a sampling firefly is not);
- ROI noise: rms of the two seeds' difference / sqrt(2), relative to the mean Y, in the paper's
  pattern ROI (bench_quality.ROI_FRAME scaled into the window).

Writes benchmarks/results/noise.json (per frame, and the mean over frames).
"""
import argparse
import json
import platform
import tempfile
from pathlib import Path

import numpy as np
from scipy.ndimage import median_filter

import bench_quality as bq
from ledsim.headlight import parse_illumination
from ledsim.render.renderer import RenderSettings, SceneRenderer
from ledsim.render.window import Window
from ledsim.rig import Rig
from ledsim.spectra import luminance

MAPS = ("urban_grid", "rural", "highway")
FIREFLY_RATIO, FIREFLY_FLOOR_CD_M2 = 10.0, 1e-4


def fireflies(y: np.ndarray) -> np.ndarray:
    med = median_filter(y, size=5, mode="nearest")
    return (y > FIREFLY_RATIO * med) & (y > FIREFLY_FLOOR_CD_M2)


def firefly_fraction(y: np.ndarray) -> float:
    return float(np.mean(fireflies(y)))


def noise_firefly_fraction(ya: np.ndarray, yb: np.ndarray) -> float:
    """Fireflies of one seed that the other seed does not have: sampling noise, not a lamp's
    glint or a street light's head (those are there at every seed)."""
    fa, fb = fireflies(ya), fireflies(yb)
    return float((np.mean(fa & ~fb) + np.mean(fb & ~fa)) / 2)


def record(scene: str, rig, window, spp: int, ego_spp: int, seed: int) -> tuple[dict, np.ndarray, np.ndarray]:
    """(spec -> image, scene-lights image, ROI mask) of one frame at one seed."""
    settings = RenderSettings(spp=spp, ego_spp=ego_spp, seed=seed, window=window, ambient_lux=0.5)
    r = SceneRenderer(scene, rig, settings)
    rec = r.record([parse_illumination(s) for s in bq.ILLS])
    return rec.images, r.scene_lights_image(), bq.masks(r, window)["roi"]


def measure(scene: str, rig, window, spp: int, ego_spp: int) -> dict:
    (a, sa, roi), (b, _sb, _) = (record(scene, rig, window, spp, ego_spp, seed) for seed in (1, 2))
    out = {}
    for spec in bq.ILLS:
        ya, yb = luminance(a[spec]), luminance(b[spec])
        out[spec] = {"firefly_fraction": firefly_fraction(ya), "noise_firefly_fraction": noise_firefly_fraction(ya, yb),
                     "firefly_fraction_ego": firefly_fraction(luminance(a[spec] - sa)),
                     "roi_rel_noise": float(np.sqrt(np.mean((ya - yb)[roi] ** 2) / 2) / np.mean((ya + yb)[roi] / 2))}
    return out


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--spp", type=int, default=16)
    ap.add_argument("--ego-spp", type=int, nargs="+", default=[4, 16])   # ldsampler: 8 per lamp is traced at 4's count
    ap.add_argument("--size", type=int, default=160)
    ap.add_argument("--out", default=str(Path(__file__).parent / "results" / "noise.json"))
    args = ap.parse_args()
    rig = Rig.load()
    window = Window.make(640, args.size, rig.camera.width, rig.camera.height)
    result = {"command": f"python benchmarks/bench_noise.py --spp {args.spp} --ego-spp "
                         f"{' '.join(map(str, args.ego_spp))} --size {args.size}",
              "machine": platform.processor() or platform.machine(), "frames": list(MAPS), "by_ego_spp": {}}
    with tempfile.TemporaryDirectory() as tmp:
        scenes = {m: bq.frame_scene(m, Path(tmp)) for m in MAPS}
        for ego in args.ego_spp:
            per = {m: measure(scenes[m], rig, window, args.spp, ego) for m in MAPS}
            mean = {spec: {k: float(np.mean([per[m][spec][k] for m in MAPS])) for k in per[MAPS[0]][spec]}
                    for spec in bq.ILLS}
            result["by_ego_spp"][str(ego)] = {"mean": mean, "frames": per}
            print(f"ego spp {ego}: " + json.dumps(mean))
    Path(args.out).write_text(json.dumps(result, indent=2) + "\n")


if __name__ == "__main__":
    main()

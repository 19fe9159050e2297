"""Intel Open Image Denoise on ledsim's frames: error, mean bias and the checker's contrast.

    python benchmarks/bench_denoise.py          # needs pyoidn (pip install 'ledsim[denoise]')

The frames and cached references of bench_quality.py (the window 640 -> 320, references
2 x 256 spp, made here if missing), rendered with ledsim's defaults (ldsampler, light groups, 16 spp + 4 per
ego lamp), then denoised by OIDN's RT filter in HDR mode: with albedo (Mitsuba's ``aov``
integrator, 4 spp) and the exact pixel-centre normals of the ground truth as feature buffers, and
without. Reports luminance RMSE (whole image / pattern ROI / pattern edges; reference variance
subtracted), the mean bias, and the checker's Michelson contrast in the ROI - (on - off) / (on + off)
over on and off cells away from edges - relative to the reference's (the issue asks for 1 +- 0.05),
plus the CPU time of denoising. Writes benchmarks/results/denoise.json.

Also the render option ``denoise = "scene-lights"`` (ledsim/render/denoise.py): OIDN on the scene's
own lights only, the ego lamps (pattern, beams) raw - the variant "scene-lights" below.
"""
import argparse
import json
import time
from pathlib import Path

import numpy as np

import bench_quality as bq
from ledsim.headlight import parse_illumination, pattern_matrix
from ledsim.render import RigLamps, SceneRenderer
from ledsim.render.outputs import srgb_encode
from ledsim.spectra import luminance
from ledsim.render.renderer import RenderSettings
from ledsim.render.window import Window
from ledsim.rig import Rig


def checker_cells(r, gt, ref):
    m = pattern_matrix("checker0.5", r.module)
    vis = gt.headlight_visible > 0
    u = np.clip(np.nan_to_num(gt.headlight_u), 0, m.shape[1] - 1).astype(int)
    v = np.clip(np.nan_to_num(gt.headlight_v), 0, m.shape[0] - 1).astype(int)
    cell = np.where(vis, m[v, u], -1.0)
    inner = ref["roi"].astype(bool) & ~ref["edges"].astype(bool)
    return inner & (cell == 1), inner & (cell == 0)


def michelson(img, on, off):
    a, b = img[on].mean(), img[off].mean()
    return float((a - b) / (a + b))


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--frames", default="urban_grid,rural,highway,demo")
    ap.add_argument("--quick", action="store_true", help="the demo street at 640 -> 160, a 64-spp reference")
    ap.add_argument("--size", type=int, default=None, help="window side in pixels (default 320; --quick: 160)")
    ap.add_argument("--ref-spp", type=int, default=None, help="reference spp (default 512; --quick: 64)")
    args = ap.parse_args()
    try:
        import pyoidn
    except ImportError:
        print("bench_denoise: pyoidn is not installed (pip install 'ledsim[denoise]'); skipped")
        return
    import mitsuba as mi

    size, ref_spp = (160, 64) if args.quick else (320, 512)
    size, ref_spp = args.size or size, args.ref_spp or ref_spp
    rig = Rig.load(None)
    white = rig.camera.exposure_white_cd_m2
    lamps = RigLamps(rig)
    window = Window.make(640, size, rig.camera.width, rig.camera.height)
    rows = []
    bq.CACHE.mkdir(parents=True, exist_ok=True)
    for name in ("demo",) if args.quick else args.frames.split(","):
        scene = bq.frame_scene(name, bq.CACHE)
        ref = bq.reference(name, scene, rig, window, ref_spp, lamps)   # cached, shared with bench_quality
        r = SceneRenderer(scene, rig, RenderSettings(window=window), lamps=lamps)
        denoised = lambda: SceneRenderer(scene, rig, RenderSettings(window=window, denoise="scene-lights"),  # noqa: E731
                                         lamps=lamps)
        denoised().scene_lights_image()   # warm-up: the kernel compiled, OIDN's device set up (~1.4 s)
        rd = denoised()
        scene_cpu_s = {}
        for label, renderer in (("raw", r), ("scene-lights", rd)):
            t0 = time.process_time()
            renderer.scene_lights_image()
            scene_cpu_s[label] = time.process_time() - t0
        gt = r.ground_truth()
        on, off = checker_cells(r, gt, ref)
        t0 = time.process_time()
        albedo = np.asarray(mi.render(r.loaded.scene, sensor=r.loaded.sensor, spp=4, seed=5,
                                      integrator=mi.load_dict({"type": "aov", "aovs": "albedo:albedo"})))
        albedo = np.ascontiguousarray(np.clip(albedo[..., :3], 0, 1), np.float32)
        t_albedo = time.process_time() - t0
        normals = np.ascontiguousarray(np.nan_to_num(gt.normals), np.float32)
        for spec in bq.ILLS:
            img = np.ascontiguousarray(r.render(parse_illumination(spec)))
            t0 = time.process_time()
            with_aux = pyoidn.denoise(img, albedo, normals, hdr=True)
            t_denoise = time.process_time() - t0
            variants = {"raw": img, "oidn+albedo+normals": with_aux, "oidn": pyoidn.denoise(img, hdr=True),
                        "scene-lights": rd.render(parse_illumination(spec))}
            row = {"frame": name, "illumination": spec, "denoise_cpu_s": t_denoise, "albedo_cpu_s": t_albedo,
                   "scene_lights_image_cpu_s": scene_cpu_s}
            refl = ref[f"ref_{spec}"]
            for label, im in variants.items():
                lum = luminance(im)
                e = {k: float(np.sqrt(max(np.mean((lum[m] - refl[m]) ** 2) - np.mean(ref[f"refvar_{spec}"][m]), 0.0)))
                     for k, m in ((k, ref[k].astype(bool)) for k in ("image", "roi", "edges"))}
                e["bias"] = float(lum.mean() / refl.mean() - 1)
                # what the network sees: the 8-bit input (exposure white -> 1, sRGB), and the L1 of
                # luminance, which the few bright lamp pixels at the horizon do not dominate
                e["ldr_rmse"] = float(np.sqrt(np.mean((srgb_encode(np.clip(lum / white, 0, 1))
                                                       - srgb_encode(np.clip(refl / white, 0, 1))) ** 2)))
                e["l1_rel"] = float(np.abs(lum - refl).mean() / refl.mean())
                if spec == "checker0.5":
                    e["michelson_vs_ref"] = michelson(lum, on, off) / michelson(refl, on, off)
                row[label] = e
            rows.append(row)
            print(f"{name:<11} {spec:<10} " + "  ".join(
                f"{k}: rmse {v['image']:.3g}/{v['roi']:.3g}/{v['edges']:.3g} L1 {v['l1_rel']:.3f} 8-bit {v['ldr_rmse']:.4f}"
                f" bias {100 * v['bias']:+.2f}%"
                + (f" contrast {v['michelson_vs_ref']:.3f}" if "michelson_vs_ref" in v else "")
                for k, v in row.items() if k in variants) + f"  (OIDN {t_denoise:.2f} CPU-s; scene-lights image {scene_cpu_s['raw']:.2f} raw,"
                f" {scene_cpu_s['scene-lights']:.2f} denoised)", flush=True)
        del r
    tag = "_quick" if args.quick else (f"_{size}" if size != 320 else "")
    out = Path(__file__).with_name("results") / f"denoise{tag}.json"
    out.write_text(json.dumps(rows, indent=2) + "\n")


if __name__ == "__main__":
    main()

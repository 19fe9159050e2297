"""Relighting vs true renders: cost per extra pattern and a 5-pattern study end to end, one run.

    python benchmarks/bench_relight.py                  # 3 frames, the trainer's window 640 -> 160
    python benchmarks/bench_relight.py --size 320

Frames: the demo street and frame 0 of two procedural maps (urban_grid, rural), the rig's camera
with the DMD module; five patterns: checker0.5 / 0.25 / 0.125, hlines0.5 and an image pattern.
CPU time of this process (``time.process_time``: drjit's threads included; the machine is shared),
kernels compiled before timing (bench_quality.cpu: a call that compiled is run again), each
measurement the least of ``--repeats`` calls (the machine is shared). Per frame:

- true render of a pattern: ``render_ego`` (the module's image; the scene lights are shared by
  every illumination either way), textures memoised as in a dataset run (RigLamps);
- extra pattern, relit: ``Relighter.hd_image`` once the frame is captured (one compose kernel;
  each pattern's texture is uploaded once per process, as in a dataset worker, before timing); the
  capture itself (one trace of the module's light, with the first pattern's composition) apart;
- 5-pattern study end to end: scene load + ground truth + scene lights + the five pattern
  images, five true renders vs one capture + five composes (a new SceneRenderer each, kernels warm).

Accuracy in the same run: relit vs true at the same seed (max |difference| / max), and relative L1
over lit pixels at other seeds over the noise floor (two true renders of other seeds). Writes
benchmarks/results/relight.json.
"""
import argparse
import json
import platform
import tempfile
import time
from pathlib import Path

import numpy as np

import bench_quality as bq
from ledsim.headlight import module_preset, parse_illumination
from ledsim.io import write_png
from ledsim.render import RigLamps
from ledsim.render.relight import Relighter, lookup_texture
from ledsim.render.renderer import RenderSettings, SceneRenderer
from ledsim.render.window import Window
from ledsim.rig import Rig
from ledsim.spectra import luminance

ROOT = Path(__file__).resolve().parents[1]
PATTERNS = ("checker0.5", "checker0.25", "checker0.125", "hlines0.5")


def image_pattern(folder: Path) -> str:
    yy, xx = np.mgrid[0:64, 0:128]
    p = folder / "rings.png"
    write_png(p, ((np.hypot(xx - 64, 2 * (yy - 32)) // 6 % 2) * 255).astype(np.uint8))
    return f"image:{p}"


def label(spec: str) -> str:
    """The spec without the temporary folder of the image pattern."""
    return spec.split(":")[0] + ":" + Path(spec.split(":", 1)[1]).name if spec.startswith("image:") else spec


def best(fn, repeats: int):
    """(result, least CPU seconds of ``repeats`` timed calls): the machine is shared, so a call's
    time is its own plus whatever the neighbours steal; the least is the closest to its own."""
    out, t = bq.cpu(fn)
    for _ in range(repeats - 1):
        t0 = time.process_time()
        out = fn()
        t = min(t, time.process_time() - t0)
    return out, t


def rel_l1(a, b, mask):
    return float(np.abs(luminance(a) - luminance(b))[mask].sum() / luminance(b)[mask].sum())


def study(scene, rig, settings, lamps, ills, relight: bool):
    """Load + ground truth + scene lights + every pattern image: the end-to-end study."""
    r = SceneRenderer(scene, rig, settings, lamps=lamps)
    r.ground_truth()
    src = Relighter(r) if relight else r
    return [src.render(i) for i in ills]


def run_frame(name, rig, settings, lamps, ills, cache, repeats):
    scene = bq.frame_scene(name, cache)
    r = SceneRenderer(scene, rig, settings, lamps=lamps)
    gt = r.ground_truth()
    lit = gt.headlight_visible > 0.5
    rel = Relighter(r)
    for i in ills:   # build every texture once (memoised per process, as a dataset worker does)
        lookup_texture(lamps.hd_texture(i.pattern))
    true, t_true = zip(*[best(lambda i=i: r.render_ego(i), repeats) for i in ills])
    def first_pattern():   # the capture (one trace of the module's light) + the first compose
        rel.capture = None
        rel.hd_image(ills[0])

    _, t_capture = best(first_pattern, repeats)
    relit, t_extra = zip(*[best(lambda i=i: rel.hd_image(i), repeats) for i in ills])
    others = [[r.render_ego(i, seed=s) for s in (101, 102)] for i in ills]
    acc = {}
    for i, t, x, (b, c) in zip(ills, true, relit, others):
        acc[label(i.spec)] = {"same_seed_max_rel": float(np.abs(x - t).max() / t.max()),
                       "mean_bias_rel": float(luminance(x).mean() / luminance(t).mean() - 1),
                       "l1_over_noise_floor": rel_l1(x, b, lit) / rel_l1(c, b, lit)}
    _, e2e_true = best(lambda: study(scene, rig, settings, lamps, ills, False), repeats)
    _, e2e_relit = best(lambda: study(scene, rig, settings, lamps, ills, True), repeats)
    out = {"true_render_cpu_s": list(t_true), "relit_extra_cpu_s": list(t_extra), "record_cpu_s": t_capture,
           "extra_over_true": float(np.mean(t_extra) / np.mean(t_true)),
           "record_over_true": float(t_capture / np.mean(t_true)),
           "study_true_cpu_s": e2e_true, "study_relit_cpu_s": e2e_relit,
           "study_speedup": e2e_true / e2e_relit,
           "study_render_only_speedup": float(np.sum(t_true) / (t_capture + np.sum(t_extra[1:]))),
           "lit_pixels": int(lit.sum()), "accuracy": acc}
    print(f"{name:<11} extra/true {out['extra_over_true']:6.3f}  record/true {out['record_over_true']:5.2f}  "
          f"study x{out['study_speedup']:.2f} (renders only x{out['study_render_only_speedup']:.2f})  "
          f"L1/noise {' '.join('%.2f' % a['l1_over_noise_floor'] for a in acc.values())}  "
          f"same-seed max {max(a['same_seed_max_rel'] for a in acc.values()):.1e}", flush=True)
    return out


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--frames", default="demo,urban_grid,rural")
    ap.add_argument("--size", type=int, default=160, help="window size (crop 640 of the 1920x1080 frame)")
    ap.add_argument("--spp", type=int, default=16, help="scene-lights spp (patterns: spp / 4, the default)")
    ap.add_argument("--repeats", type=int, default=3, help="timed calls per measurement (the least is kept)")
    ap.add_argument("--out", default=str(ROOT / "benchmarks" / "results" / "relight.json"))
    args = ap.parse_args()
    module = module_preset("dmd")
    rig = Rig.load(None).with_module(module)
    window = Window.make(640, args.size, rig.camera.width, rig.camera.height)
    settings = RenderSettings(spp=args.spp, ambient_lux=0.5, window=window)
    lamps = RigLamps(rig, module=module)
    import drjit as dr

    dr.set_flag(dr.JitFlag.KernelHistory, True)
    t0 = time.perf_counter()
    frames = {}
    with tempfile.TemporaryDirectory() as tmp:
        cache = Path(tmp)
        ills = [parse_illumination(s) for s in (*PATTERNS, image_pattern(cache))]
        for name in args.frames.split(","):
            frames[name] = run_frame(name, rig, settings, lamps, ills, cache, args.repeats)
    geo = {k: float(np.exp(np.mean([np.log(f[k]) for f in frames.values()])))
           for k in ("extra_over_true", "record_over_true", "study_speedup", "study_render_only_speedup")}
    print("geometric means: " + ", ".join(f"{k} {v:.3f}" for k, v in geo.items()) +
          f"; run took {time.perf_counter() - t0:.0f} s wall")
    result = {"frames": frames, "geomean": geo, "size": args.size, "spp": args.spp,
              "pattern_spp": settings.lamp_spp(1), "patterns": [label(i.spec) for i in ills],
              "module": "dmd", "sampler": settings.sampler, "machine": platform.processor() or platform.machine(),
              "wall_s": time.perf_counter() - t0}
    Path(args.out).parent.mkdir(parents=True, exist_ok=True)
    Path(args.out).write_text(json.dumps(result, indent=1))


if __name__ == "__main__":
    main()

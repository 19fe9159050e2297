"""Error at equal CPU time: the figure of merit of every rendering change.

    python benchmarks/bench_quality.py                 # 4 frames, the trainer's window 640 -> 320
    python benchmarks/bench_quality.py --quick         # 2 frames at 640 -> 160, one seed
    python benchmarks/bench_quality.py --fixed         # + fixed-spp comparisons with today's 32 spp

Frames: frame 0 of three procedural maps (urban_grid, rural, highway) and the demo street. Each
frame pair (checker0.5 + hb) is compared with a reference rendered once (one pass, multijitter,
two halves of ``--ref-spp`` / 2 with their own seeds) and cached under benchmarks/cache/. The
reference's own noise is measured from its two halves (var of their mean = mean((A - B)^2) / 4)
and subtracted from every configuration's mean squared error, so a finite reference does not
flatter the noisier configurations.

Each configuration gets the CPU time (``time.process_time``: every thread of this process, drjit's
included; the machine is shared, so wall time would measure the neighbours) that today's renderer
(independent sampler, one pass per illumination, ``--budget-spp``) takes for the pair: a probe
render gives its CPU time per sample, the spp is scaled to the budget (rounded to what the
sampler takes) and the final render's error is normalised to the budget exactly by
RMSE * sqrt(t / budget) (Monte Carlo error ~ 1 / sqrt(time)). Regions: the whole image, the
paper's pattern ROI (full-frame x 680-1180, y 550-640, scaled into the window) and the pattern's
edges (lit pixels whose headlight_uv cell differs from a 4-neighbour's). Luminance, cd/m^2.
Ratios are to today's configuration, per frame and as a geometric mean over frames. Writes
benchmarks/results/quality.json.
"""
import argparse
import gc
import json
import platform
import time
from pathlib import Path

import numpy as np

from ledsim.headlight import parse_illumination, pattern_matrix
from ledsim.spectra import luminance
from ledsim.render.renderer import RenderSettings, SceneRenderer, ego_seed
from ledsim.sampling import effective_spp
from ledsim.render.window import Window
from ledsim.rig import Rig

ROOT = Path(__file__).resolve().parents[1]
CACHE = ROOT / "benchmarks" / "cache" / "quality"
ILLS = ("checker0.5", "hb")
ROI_FRAME = (680, 1180, 550, 640)      # x0, x1, y0, y1 in 1920x1080 pixels (the paper's ROI)
REF_SEEDS = (1000, 1001)
# name -> (sampler, light groups, ego ratio[, joint]): groups render the scene lights at S spp and
# each ego image at S * ratio spp per lit lamp (the high beam has two lamps, the pattern one);
# "joint": both illuminations' ego lamps in one trace at S * ratio spp (render/ego_pass.py)
CONFIGS = {
    "today": ("independent", False, None),
    "multijitter": ("multijitter", False, None),
    "ldsampler": ("ldsampler", False, None),
    "groups": ("independent", True, 0.25),
    "groups+multijitter": ("multijitter", True, 0.25),
    "groups+multijitter 1:1": ("multijitter", True, 1.0),
    "groups+ldsampler": ("ldsampler", True, 0.25),
    "groups+ldsampler joint": ("ldsampler", True, 0.25, True),
    "groups+multijitter joint": ("multijitter", True, 0.25, True),
    "groups+ldsampler joint 1:1": ("ldsampler", True, 1.0, True),
    "groups+multijitter joint 1:2": ("multijitter", True, 0.5, True),
}
# Fixed sample counts, no time equalisation: today's default (32 spp, one pass, independent)
# against the new default's sampler and groups at fewer samples - same error for less time?
# "+ dn": the scene-lights image denoised (--denoise scene-lights, render/denoise.py; ego lamps raw).
# "joint": one ego trace for both illuminations (render/ego_pass.py), ``ego`` spp, every lamp.
# name -> (sampler, light groups, scene spp, ego spp per lamp[, denoise[, joint]])
FIXED = {"today 32 spp": ("independent", False, 32, 0), "ld 16 + 4/lamp": ("ldsampler", True, 16, 4),
         "ld 4 + 4/lamp": ("ldsampler", True, 4, 4), "ld 4 + 1/lamp": ("ldsampler", True, 4, 1),
         "mj 8 + 2/lamp": ("multijitter", True, 8, 2), "mj 12 + 3/lamp": ("multijitter", True, 12, 3),
         "mj 9 + 3/lamp": ("multijitter", True, 9, 3), "mj 8 + 3/lamp": ("multijitter", True, 8, 3),
         "mj 8 + 3/lamp + dn": ("multijitter", True, 8, 3, True), "mj 12 + 3/lamp + dn": ("multijitter", True, 12, 3, True),
         "ld 16 + 4 joint": ("ldsampler", True, 16, 4, False, True), "mj 12 + 3 joint": ("multijitter", True, 12, 3, False, True),
         "mj 9 + 3 joint": ("multijitter", True, 9, 3, False, True), "mj 12 + 2 joint": ("multijitter", True, 12, 2, False, True),
         "ld 16 + 16 joint": ("ldsampler", True, 16, 16, False, True), "mj 12 + 6 joint": ("multijitter", True, 12, 6, False, True),
         "mj 12 + 4 joint": ("multijitter", True, 12, 4, False, True), "mj 9 + 4 joint": ("multijitter", True, 9, 4, False, True)}
LAMPS = {"checker0.5": 1, "hb": 2}   # lit ego lamps per illumination (checked against the renderer)


def frame_scene(name: str, cache: Path) -> str:
    if name == "demo":
        return str(ROOT / "scenes" / "demo_street.xml")
    from ledsim.scenes import generate_frame, write_frame

    return str(write_frame(generate_frame(name, 0, 0), cache / f"scene-{name}"))


def masks(r: SceneRenderer, window: Window) -> dict:
    gt = r.ground_truth()
    h, w = gt.depth_z.shape
    s, (left, top) = float(window.scale), window.crop_offset
    x0, x1, y0, y1 = ROI_FRAME
    roi = np.zeros((h, w), bool)
    roi[max(int((y0 - top) * s), 0):max(int((y1 - top) * s), 0), max(int((x0 - left) * s), 0):max(int((x1 - left) * s), 0)] = True
    m = pattern_matrix(ILLS[0], r.module)
    lit = gt.headlight_visible > 0
    u = np.clip(np.nan_to_num(gt.headlight_u), 0, m.shape[1] - 1).astype(int)
    v = np.clip(np.nan_to_num(gt.headlight_v), 0, m.shape[0] - 1).astype(int)
    cell = np.where(lit, m[v, u], -1.0)
    edge = np.zeros_like(lit)
    for axis in (0, 1):
        d = np.diff(cell, axis=axis) != 0
        both = np.diff(lit.astype(int), axis=axis) == 0
        both &= np.take(lit, range(lit.shape[axis] - 1), axis=axis)
        k = d & both
        if axis == 0:
            edge[:-1] |= k
            edge[1:] |= k
        else:
            edge[:, :-1] |= k
            edge[:, 1:] |= k
    return {"image": np.ones((h, w), bool), "roi": roi, "edges": edge}


def cpu(fn):
    """(result, CPU seconds of this process) of ``fn`` with every kernel it needs already compiled.

    drjit bakes the sample count into the render kernel, so a new spp compiles once (~0.5-1 CPU-s,
    then cached on disk): a per-frame cost (bench_render), not a cost per sample. A call that
    compiled anything is run again and the second run timed. (Subtracting the compile time that
    drjit reports does not work on a loaded machine: it is wall time.)"""
    import drjit as dr

    for _ in range(2):
        dr.kernel_history()   # clears the history
        t0 = time.process_time()
        out = fn()
        t = time.process_time() - t0
        if all(k.get("cache_hit") for k in dr.kernel_history([dr.KernelType.JIT])):
            break
    return out, t


def render_pair(r: SceneRenderer, groups: bool, spp: int, ego_spp: int, sampler: str, seed: int = 1,
                denoise: bool = False, joint: bool = False) -> dict:
    ills = [parse_illumination(s) for s in ILLS]
    if not groups:
        return {s: luminance(r.render_one_pass(i, spp, seed)) for s, i in zip(ILLS, ills)}
    scene = r.render_scene_lights(spp, seed)
    if denoise:   # as RenderSettings(denoise="scene-lights") does it, inside the timed call
        from ledsim.render.denoise import denoise_scene_lights
        scene = denoise_scene_lights(scene, r.ground_truth().emitter)
    if joint:
        ego = r.render_ego_joint(ills, ego_spp, ego_seed(seed))
        return {s: luminance(scene + ego[s]) for s in ILLS}
    return {s: luminance(scene + r.render_ego(i, effective_spp(sampler, ego_spp * LAMPS[s], at_least=True), ego_seed(seed)))
            for s, i in zip(ILLS, ills)}


def reference(name, scene, rig, window, ref_spp, lamps):
    path = CACHE / f"{name}_{window.size[0]}_{ref_spp}.npz"
    if path.exists():
        return dict(np.load(path))
    r = SceneRenderer(scene, rig, RenderSettings(sampler="multijitter", light_groups=False, window=window), lamps=lamps)
    out = masks(r, window)
    for s in ILLS:
        ill = parse_illumination(s)
        a, b = (luminance(r.render_one_pass(ill, ref_spp // 2, seed)) for seed in REF_SEEDS)
        out[f"ref_{s}"] = (a + b) / 2
        out[f"refvar_{s}"] = (a - b) ** 2 / 4   # per-pixel estimate of the reference's own variance
    del r
    gc.collect()
    path.parent.mkdir(parents=True, exist_ok=True)
    np.savez_compressed(path, **out)
    return out


def errors(runs: list, ref: dict) -> dict:
    """RMSE per region and illumination over the repeats (their mean squared errors averaged),
    less the reference's own variance; ``per_seed``: the pair RMSE of each repeat."""
    out = {}
    for region in ("image", "roi", "edges"):
        m = ref[region].astype(bool)
        per, seeds = {}, []
        for s in ILLS:
            mses = [float(np.mean((images[s][m] - ref[f"ref_{s}"][m]) ** 2) - np.mean(ref[f"refvar_{s}"][m]))
                    for images in runs]
            seeds.append(mses)
            per[s] = {"rmse": float(np.sqrt(max(np.mean(mses), 0.0))), "mean_ref": float(ref[f"ref_{s}"][m].mean()),
                      "bias": float(np.mean([images[s][m].mean() for images in runs]) / ref[f"ref_{s}"][m].mean() - 1)}
        per["pair_rmse"] = float(np.sqrt(np.mean([per[s]["rmse"] ** 2 for s in ILLS])))
        per["per_seed"] = [float(np.sqrt(max(np.mean(k), 0.0))) for k in zip(*seeds)]
        out[region] = per
    return out


def pair_samples(spp: tuple, groups: bool, sampler: str, joint: bool = False) -> int:
    """Samples per pixel the pair takes: 2 one-pass images, or scene lights + 2 ego images (or one
    joint ego trace)."""
    if not groups:
        return len(ILLS) * spp[0]
    if joint:
        return spp[0] + effective_spp(sampler, spp[1], at_least=True)
    return spp[0] + sum(effective_spp(sampler, spp[1] * LAMPS[s], at_least=True) for s in ILLS)


def spps(sampler: str, groups: bool, total: float, ego_ratio: float) -> tuple:
    """(one-pass or scene-lights spp, ego spp per lamp) of a pair of about ``total`` samples per pixel."""
    def take(n):   # the sampler's count nearest to n (ldsampler: powers of 4, nearest in log)
        n = max(n, 1.0)
        return 4 ** max(int(round(np.log(n) / np.log(4))), 1) if sampler == "ldsampler" else \
            effective_spp(sampler, max(int(round(n)), 1))
    if not groups:
        return take(total / len(ILLS)), 0
    scene = total / (1 + sum(LAMPS.values()) * ego_ratio)
    return take(scene), max(int(round(scene * ego_ratio)), 1) if sampler != "ldsampler" else take(scene * ego_ratio)


def run_frame(name, rig, window, args, lamps):
    CACHE.mkdir(parents=True, exist_ok=True)
    scene = frame_scene(name, CACHE)
    ref = reference(name, scene, rig, window, args.ref_spp, lamps)
    results, budget = {}, None
    by_sampler = {}
    for cname, (sampler, groups, ratio, *joint) in CONFIGS.items():
        by_sampler.setdefault(sampler, []).append((cname, groups, ratio, bool(joint)))
    for sampler in sorted(set(by_sampler) | ({c[0] for c in FIXED.values()} if args.fixed else set())):
        r = SceneRenderer(scene, rig, RenderSettings(sampler=sampler, window=window), lamps=lamps)
        assert all(r.lit_lamps(parse_illumination(s)) == n for s, n in LAMPS.items())
        r.ground_truth()   # once per scene (the dataset's cost too), never inside a timed render
        for cname, groups, ratio, joint in by_sampler.get(sampler, []):
            probe = spps(sampler, groups, 2 * args.budget_spp, ratio)
            _, t_probe = cpu(lambda: render_pair(r, groups, *probe, sampler, joint=joint))
            # today's configuration sets the budget; the others scale their probe's samples to it
            final = probe if budget is None else \
                spps(sampler, groups, pair_samples(probe, groups, sampler, joint) * budget / t_probe, ratio)
            runs, times = [], []
            for seed in range(1, args.repeats + 1):
                images, t = cpu(lambda: render_pair(r, groups, *final, sampler, seed, joint=joint))
                runs.append(images)
                times.append(t)
            t = float(np.mean(times))
            if budget is None:
                budget = float(np.mean(times + [t_probe]))
                results["timing_spread_rel"] = (max(times + [t_probe]) - min(times + [t_probe])) / budget
            e = errors(runs, ref)
            norm = float(np.sqrt(t / budget))
            for region in e.values():
                region["pair_rmse_equal_time"] = region["pair_rmse"] * norm
                for s in ILLS:
                    region[s]["rmse_equal_time"] = region[s]["rmse"] * norm
            results[cname] = {"spp": final[0], "ego_spp": final[1] if groups else None, "cpu_s": t,
                              "probe_cpu_s": t_probe, "errors": e}
            print(f"  {name:<11} {cname:<20} spp {final[0]:>3}{'+' + str(final[1]) if groups else '':<4} "
                  f"cpu {t:6.2f} s  rmse image {e['image']['pair_rmse_equal_time']:.4g}  roi "
                  f"{e['roi']['pair_rmse_equal_time']:.4g}  edges {e['edges']['pair_rmse_equal_time']:.4g}", flush=True)
        for fname, (fs, groups, spp, ego, *extra) in FIXED.items():
            if fs != sampler or not args.fixed:
                continue
            runs, times = [], []
            for seed in range(1, args.repeats + 1):
                images, t = cpu(lambda: render_pair(r, groups, spp, ego, sampler, seed, *map(bool, extra)))
                runs.append(images)
                times.append(t)
            e = errors(runs, ref)
            results.setdefault("fixed", {})[fname] = {"spp": spp, "ego_spp": ego, "cpu_s": float(np.mean(times)),
                                                      "errors": e}
            print(f"  {name:<11} fixed {fname:<16} cpu {np.mean(times):6.2f} s  rmse image "
                  f"{e['image']['pair_rmse']:.4g}  roi {e['roi']['pair_rmse']:.4g}  edges {e['edges']['pair_rmse']:.4g}")
        del r
        gc.collect()
    results["budget_cpu_s"] = budget
    results["pixels"] = {k: int(ref[k].sum()) for k in ("image", "roi", "edges")}
    return results


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--frames", default="urban_grid,rural,highway,demo")
    ap.add_argument("--size", type=int, default=320, help="window size (crop 640 of the 1920x1080 frame)")
    ap.add_argument("--budget-spp", type=int, default=16, help="today's spp per illumination: the time budget")
    ap.add_argument("--configs", default=",".join(CONFIGS), help="comma-separated subset (today is always run)")
    ap.add_argument("--ref-spp", type=int, default=512)
    ap.add_argument("--repeats", type=int, default=3, help="seeds per configuration (errors averaged)")
    ap.add_argument("--fixed", action="store_true", help="also the fixed-spp comparisons (FIXED)")
    ap.add_argument("--fixed-configs", default=",".join(FIXED), help="comma-separated subset of FIXED "
                    "(today 32 spp is always run)")
    ap.add_argument("--out", default=str(ROOT / "benchmarks" / "results" / "quality.json"))
    ap.add_argument("--quick", action="store_true", help="2 frames, 640 -> 160, 1 seed, 64-spp reference")
    args = ap.parse_args()
    if args.quick:
        args.frames, args.size, args.repeats, args.ref_spp, args.budget_spp = "urban_grid,demo", 160, 1, 64, 8
        args.out = str(Path(args.out).with_name("quality_quick.json"))
    for name in [c for c in CONFIGS if c != "today" and c not in args.configs.split(",")]:
        del CONFIGS[name]
    for name in [c for c in FIXED if c != "today 32 spp" and c not in args.fixed_configs.split(",")]:
        del FIXED[name]
    rig = Rig.load(None)
    window = Window.make(640, args.size, rig.camera.width, rig.camera.height)
    from ledsim.render import RigLamps

    lamps = RigLamps(rig)
    import drjit as dr

    dr.set_flag(dr.JitFlag.KernelHistory, True)
    t0 = time.perf_counter()
    frames = {}
    for name in args.frames.split(","):
        frames[name] = run_frame(name, rig, window, args, lamps)
    ratios = {}
    for cname in CONFIGS:
        ratios[cname] = {}
        for region in ("image", "roi", "edges"):
            per = {f: frames[f][cname]["errors"][region]["pair_rmse_equal_time"] /
                   frames[f]["today"]["errors"][region]["pair_rmse_equal_time"] for f in frames}
            ratios[cname][region] = {"per_frame": per, "geomean": float(np.exp(np.mean(np.log(list(per.values())))))}
    print(f"\nerror at equal CPU time relative to today (independent, one pass, {args.budget_spp} spp), "
          f"window 640->{args.size}, geometric mean over {', '.join(frames)}")
    print(f"{'config':<20} {'image':>7} {'ROI':>7} {'edges':>7}   per-frame ROI")
    for cname, reg in ratios.items():
        print(f"{cname:<20} {reg['image']['geomean']:7.2f} {reg['roi']['geomean']:7.2f} {reg['edges']['geomean']:7.2f}   "
              + " ".join(f"{v:.2f}" for v in reg["roi"]["per_frame"].values()))
    noise = {f: {c: frames[f][c]["errors"]["roi"]["hb"]["rmse"] / frames[f][c]["errors"]["roi"]["hb"]["mean_ref"] /
                 (frames[f][c]["errors"]["roi"]["checker0.5"]["rmse"] / frames[f][c]["errors"]["roi"]["checker0.5"]["mean_ref"])
                 for c in CONFIGS} for f in frames}
    print("relative noise in the ROI, high beam / pattern: " +
          "; ".join(f"{c} " + " ".join(f"{noise[f][c]:.2f}" for f in frames) for c in CONFIGS))
    rep = [frames[f]["timing_spread_rel"] for f in frames]
    print(f"CPU time of today's pair over {args.repeats + 1} identical-cost renders: spread (max - min) / mean "
          f"{100 * max(rep):.1f} % at worst; run took {time.perf_counter() - t0:.0f} s wall")
    if args.fixed:
        print("fixed spp (no time equalisation), error and CPU time relative to 'today 32 spp', geometric mean:")
        fixed = {}
        for fname in FIXED:
            g = {k: float(np.exp(np.mean([np.log(frames[f]["fixed"][fname]["errors"][k]["pair_rmse"] /
                                                 frames[f]["fixed"]["today 32 spp"]["errors"][k]["pair_rmse"])
                                          for f in frames]))) for k in ("image", "roi", "edges")}
            g["cpu"] = float(np.exp(np.mean([np.log(frames[f]["fixed"][fname]["cpu_s"] /
                                                    frames[f]["fixed"]["today 32 spp"]["cpu_s"]) for f in frames])))
            fixed[fname] = g
            print(f"  {fname:<16} error image {g['image']:.2f} ROI {g['roi']:.2f} edges {g['edges']:.2f}  CPU {g['cpu']:.2f}")
        ratios["fixed"] = fixed
    spread = {}
    for cname in CONFIGS:   # how far the ROI ratio moves between seeds: the benchmark's own noise
        per_seed = [np.exp(np.mean([np.log(frames[f][cname]["errors"]["roi"]["per_seed"][k] /
                                           frames[f]["today"]["errors"]["roi"]["per_seed"][k]) for f in frames]))
                    for k in range(args.repeats)]
        spread[cname] = [float(min(per_seed)), float(max(per_seed))]
    print("ROI ratio, range over single seeds: " + "; ".join(f"{c} {a:.2f}-{b:.2f}" for c, (a, b) in spread.items()))
    out = Path(args.out)
    out.parent.mkdir(exist_ok=True)
    out.write_text(json.dumps({"settings": vars(args), "ratios": ratios, "roi_ratio_seed_range": spread, "hb_over_pattern_relative_noise_roi": noise,
                               "frames": frames, "machine": platform.processor() or platform.machine(),
                               "wall_s": time.perf_counter() - t0}, indent=2) + "\n")


if __name__ == "__main__":
    main()

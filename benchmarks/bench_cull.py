"""Culling (ledsim/scenes/culling.py): what it removes, what it saves, and whether the image moves.

    python benchmarks/bench_cull.py                       # urban_grid, rural, highway; window 640 -> 320
    python benchmarks/bench_cull.py --maps urban_grid --ref-spp 256

Per frame (frame 0 of each map, the trainer's window), the scene as generated and as culled:
- triangles before / after;
- ground truth of both (depth, normals, classes, instances, headlight_uv): must be identical;
- high-spp images of both with the same two seeds (one pass, multijitter, ``--ref-spp`` / 2 each,
  bench_quality's reference recipe): the culled image's mean bias against the uncut one, with the
  noise of that difference from the two seeds; RMSE(cull seed A - uncut seed B) / RMSE(uncut A -
  uncut B), which is 1 when culling only changes noise; and the share of pixels whose value moved at
  the same seed (paths that touched a culled piece);
- the defaults (ldsampler, light groups, 16 + 4 per lamp), 3 seeds each: CPU time of the pair and
  its error against the uncut reference at equal time (RMSE x sqrt(t / t_uncut)), whole image,
  pattern ROI, edges.
CPU time of the process (the machine is shared). Writes benchmarks/results/cull.json.
"""
import argparse
import gc
import json
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from bench_quality import ILLS, cpu, errors, masks, render_pair  # noqa: E402

from ledsim.headlight import parse_illumination  # noqa: E402
from ledsim.render import RigLamps  # noqa: E402
from ledsim.render.renderer import RenderSettings, SceneRenderer  # noqa: E402
from ledsim.render.window import Window  # noqa: E402
from ledsim.rig import Rig  # noqa: E402
from ledsim.scenes import generate_frame, write_frame  # noqa: E402
from ledsim.scenes.culling import cull_for_rig  # noqa: E402
from ledsim.spectra import luminance  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
CACHE = ROOT / "benchmarks" / "cache" / "cull"
SEEDS = (1000, 1001)
GT_FIELDS = ("depth_z", "depth_radial", "semantic", "instance", "headlight_u", "headlight_v", "headlight_visible")


def ground_truth_diff(a, b) -> dict:
    out = {}
    for f in GT_FIELDS:
        x, y = np.asarray(getattr(a, f)), np.asarray(getattr(b, f))
        out[f] = int(np.sum(~((x == y) | (np.isnan(x) & np.isnan(y)) if x.dtype.kind == "f" else x == y)))
    out["normals"] = int(np.sum(np.any(np.asarray(a.normals) != np.asarray(b.normals), axis=-1)))
    return out


def high_spp(r, spp):
    return {s: [luminance(r.render_one_pass(parse_illumination(s), spp // 2, seed)) for seed in SEEDS] for s in ILLS}


def compare(cut: dict, ref: dict, m) -> dict:
    out = {}
    for s in ILLS:
        (ca, cb), (ra, rb) = cut[s], ref[s]
        d = (ca + cb) / 2 - (ra + rb) / 2
        # the noise of the difference of two 2-seed means, from the seeds' own scatter
        noise = np.sqrt(np.mean(((ca - cb) ** 2 + (ra - rb) ** 2)[m]) / 4 / m.sum())
        mean_ref = float(((ra + rb) / 2)[m].mean())
        out[s] = {"bias_rel": float(d[m].mean()) / mean_ref, "bias_noise_rel": float(noise) / mean_ref,
                  "rmse_ratio_cross_seed": float(np.sqrt(np.mean((ca - rb)[m] ** 2)) / np.sqrt(np.mean((ra - rb)[m] ** 2))),
                  "same_seed_changed_share": float(np.mean((ca != ra)[m]))}
    return out


def run_map(name, rig, window, lamps, args):
    frame = generate_frame(name, 0, 0)
    culled, rep = cull_for_rig(frame, rig, window and window.crop_box)
    scenes = {"uncut": str(write_frame(frame, CACHE / f"{name}-uncut")),
              "culled": str(write_frame(culled, CACHE / f"{name}-culled"))}
    row = {"triangles": [rep.triangles_before, rep.triangles_after], "by_class": rep.by_class}
    gts, hi = {}, {}
    for key, xml in scenes.items():
        r = SceneRenderer(xml, rig, RenderSettings(sampler="multijitter", light_groups=False, window=window), lamps=lamps)
        gts[key] = r.ground_truth()
        if key == "uncut":
            regions = masks(r, window)
        hi[key] = high_spp(r, args.ref_spp)
        del r
        gc.collect()
    # timing: the two scenes alternate (one live scene at a time), so drifts of the shared
    # machine's load fall on both alike
    res = {key: {"runs": [], "times": []} for key in scenes}
    for seed in range(1, args.repeats + 1):
        for key, xml in scenes.items():
            r = SceneRenderer(xml, rig, RenderSettings(window=window), lamps=lamps)
            images, t = cpu(lambda: render_pair(r, True, 16, 4, "ldsampler", seed))
            res[key]["runs"].append(images)
            res[key]["times"].append(t)
            del r
            gc.collect()
    for v in res.values():
        v["cpu_s"], v["cpu_spread"] = float(np.mean(v["times"])), float(np.ptp(v["times"]) / np.mean(v["times"]))
    row["ground_truth_pixels_differing"] = ground_truth_diff(gts["uncut"], gts["culled"])
    ref = dict(regions)
    for s in ILLS:
        a, b = hi["uncut"][s]
        ref[f"ref_{s}"], ref[f"refvar_{s}"] = (a + b) / 2, (a - b) ** 2 / 4
    row["high_spp"] = {reg: compare(hi["culled"], hi["uncut"], regions[reg].astype(bool)) for reg in ("image", "roi")}
    t0 = res["uncut"]["cpu_s"]
    row["defaults"] = {}
    for key in scenes:
        e = errors(res[key]["runs"], ref)
        norm = np.sqrt(res[key]["cpu_s"] / t0)
        row["defaults"][key] = {"cpu_s": res[key]["cpu_s"], "cpu_spread": res[key]["cpu_spread"],
                                **{reg: e[reg]["pair_rmse"] * norm for reg in ("image", "roi", "edges")}}
    u, c = row["defaults"]["uncut"], row["defaults"]["culled"]
    row["ratios"] = {"cpu": c["cpu_s"] / u["cpu_s"], **{reg: c[reg] / u[reg] for reg in ("image", "roi", "edges")}}
    hs = row["high_spp"]["image"]
    bias = ", ".join(f"{s} {hs[s]['bias_rel']:+.3%} +- {hs[s]['bias_noise_rel']:.3%}" for s in ILLS)
    cross = ", ".join(f"{hs[s]['rmse_ratio_cross_seed']:.3f}" for s in ILLS)
    print(f"{name:<11} triangles {rep.triangles_before} -> {rep.triangles_after} ({rep.share_removed:.1%})  "
          f"GT differing px {sum(row['ground_truth_pixels_differing'].values())}  "
          f"bias {bias}  cross-seed RMSE ratio {cross}  "
          f"CPU {row['ratios']['cpu']:.3f}x  equal-time error image {row['ratios']['image']:.3f} "
          f"roi {row['ratios']['roi']:.3f} edges {row['ratios']['edges']:.3f}", flush=True)
    return row


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--maps", default="urban_grid,rural,highway")
    ap.add_argument("--window", type=int, default=320, help="window size (crop 640)")
    ap.add_argument("--ref-spp", type=int, default=256, help="high-spp images: two seeds of half this each")
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--out", default=str(ROOT / "benchmarks" / "results" / "cull.json"))
    ap.add_argument("--quick", action="store_true", help="rural, 640 -> 160, 64 spp, 1 repeat")
    args = ap.parse_args()
    if args.quick:
        args.maps, args.window, args.ref_spp, args.repeats = "rural", 160, 64, 1
        args.out = str(Path(args.out).with_name("cull_quick.json"))
    rig = Rig.load(None)
    lamps = RigLamps(rig)
    window = Window.make(640, args.window, rig.camera.width, rig.camera.height)
    rows = {m: run_map(m, rig, window, lamps, args) for m in args.maps.split(",")}
    Path(args.out).write_text(json.dumps({"settings": vars(args), "rows": rows}, indent=2) + "\n")


if __name__ == "__main__":
    main()

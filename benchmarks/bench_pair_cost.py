"""CPU seconds of one frame pair (checker0.5 + hb + ground truth), today's settings vs the new ones.

    python benchmarks/bench_pair_cost.py                        # 1080p and the 640->320 window, 3 maps
    python benchmarks/bench_pair_cost.py --maps urban_grid --sizes full

"today": independent sampler, one pass per illumination, 32 spp (ledsim before issue 12). "new":
``--sampler`` (default ldsampler) with light groups, scene lights at ``--spp`` (16) and
``--ego-spp`` (4) per lit ego lamp, both illuminations' ego lamps in one trace (render/ego_pass.py)
- ledsim's defaults now - which bench_quality.py ``--fixed`` measures at 0.61x today's error over
the image and 0.33x in the pattern ROI (window 640->320, quality_joint2.json). ``--separate-ego``
adds "new" with one ego render per illumination (before the joint trace), ``--cull`` "new" with
culling. Each
configuration runs in its own process (drjit traces every live scene), frame 0 of each map, and
counts everything a frame costs: scene generation + load, kernel compilation, ground truth, both
images (no file writing). ``time.process_time`` of the process (all drjit threads); the machine is
shared, so CPU time, not wall time. Writes benchmarks/results/pair_cost.json.
"""
import argparse
import json
import platform
import subprocess
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def child(map_name: str, size: str, sampler: str, groups: bool, spp: int, ego_spp: int, cull: bool = False,
          joint: bool = True) -> dict:
    from ledsim.headlight import parse_illumination
    from ledsim.render import RigLamps, SceneRenderer
    from ledsim.render.renderer import RenderSettings
    from ledsim.render.window import Window
    from ledsim.rig import Rig
    from ledsim.scenes import generate_frame

    rig = Rig.load(None)
    lamps = RigLamps(rig)    # built once per dataset worker, not per frame: not counted
    window = None if size == "full" else Window.make(640, int(size), rig.camera.width, rig.camera.height)
    settings = RenderSettings(spp=spp, sampler=sampler, light_groups=groups, ego_spp=ego_spp or None, window=window,
                              joint_ego=joint)
    t0, w0 = time.process_time(), time.perf_counter()
    frame = generate_frame(map_name, 0, 0)
    if cull:   # ledsim/scenes/culling.py, as the dataset's ``cull = true`` does it
        from ledsim.scenes.culling import cull_for_rig
        frame = cull_for_rig(frame, rig, window and window.crop_box)[0]
    r = SceneRenderer(frame, rig, settings, lamps=lamps)   # in memory, as the dataset loads it
    t_load = time.process_time() - t0
    r.ground_truth()
    t_gt = time.process_time() - t0 - t_load
    illuminations = [parse_illumination(spec) for spec in ("checker0.5", "hb")]
    r.plan(illuminations)    # one ego trace for both (render/ego_pass.py), as SceneRenderer.record plans it
    for ill in illuminations:
        r.render(ill)
    return {"cpu_s": time.process_time() - t0, "wall_s": time.perf_counter() - w0, "load_cpu_s": t_load,
            "ground_truth_cpu_s": t_gt, "render_wall_s": r.stats.render_s, "scene_lights_wall_s": r.stats.scene_lights_s}


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--maps", default="urban_grid,rural,highway")
    ap.add_argument("--sizes", default="full,320", help="full (1920x1080) and/or window sizes (crop 640)")
    ap.add_argument("--spp", type=int, default=16)
    ap.add_argument("--ego-spp", type=int, default=4)
    ap.add_argument("--sampler", default="ldsampler")
    ap.add_argument("--skip-today", action="store_true", help="only the new configuration")
    ap.add_argument("--cull", action="store_true", help="+ the new configuration with culling (scenes/culling.py)")
    ap.add_argument("--separate-ego", action="store_true",
                    help="+ the new configuration with one ego render per illumination (no joint trace)")
    ap.add_argument("--out", default=str(ROOT / "benchmarks" / "results" / "pair_cost.json"))
    ap.add_argument("--child", nargs=8, help=argparse.SUPPRESS)
    ap.add_argument("--quick", action="store_true", help="rural, the 640 -> 320 window only")
    args = ap.parse_args()
    if args.quick:
        args.maps, args.sizes = "rural", "320"
        args.out = str(Path(args.out).with_name("pair_cost_quick.json"))
    if args.child:
        m, size, sampler, groups, spp, ego, cull, joint = args.child
        print(json.dumps(child(m, size, sampler, groups == "1", int(spp), int(ego), cull == "1", joint == "1")))
        return
    # name -> (sampler, light groups, spp, ego spp, cull, joint ego trace)
    configs = {"today": ("independent", "0", 32, 0, "0", "0"), "new": (args.sampler, "1", args.spp, args.ego_spp, "0", "1")}
    if args.separate_ego:
        configs["new, separate ego"] = (args.sampler, "1", args.spp, args.ego_spp, "0", "0")
    if args.cull:
        configs["new+cull"] = (args.sampler, "1", args.spp, args.ego_spp, "1", "1")
    if args.skip_today:
        del configs["today"]
    rows = []
    for size in args.sizes.split(","):
        for m in args.maps.split(","):
            row = {"map": m, "size": "1920x1080" if size == "full" else f"window 640->{size}"}
            for name, config in configs.items():
                out = subprocess.run([sys.executable, __file__, "--child", m, size, *map(str, config)],
                                     capture_output=True, text=True, check=True, cwd=ROOT)
                row[name] = json.loads(out.stdout.strip().splitlines()[-1])
            rows.append(row)
            today = f"today {row['today']['cpu_s']:7.1f} CPU-s  " if "today" in row else ""
            if today:
                row["cpu_ratio"] = row["new"]["cpu_s"] / row["today"]["cpu_s"]
            culled = f"new+cull {row['new+cull']['cpu_s']:7.1f} CPU-s  " if "new+cull" in row else ""
            if culled:
                row["cull_ratio"] = row["new+cull"]["cpu_s"] / row["new"]["cpu_s"]
            if "new, separate ego" in row:
                row["joint_ratio"] = row["new"]["cpu_s"] / row["new, separate ego"]["cpu_s"]
                culled += f"separate ego {row['new, separate ego']['cpu_s']:7.1f} CPU-s  "
            print(f"{row['size']:<18} {m:<11} {today}new {row['new']['cpu_s']:7.1f} CPU-s  {culled}"
                  f"(load {row['new']['load_cpu_s']:.1f}, ground truth {row['new']['ground_truth_cpu_s']:.1f})", flush=True)
            # after every row: a long run cut short keeps what it measured
            Path(args.out).write_text(json.dumps({"settings": {k: v for k, v in vars(args).items() if k != "child"},
                                                  "rows": rows, "machine": platform.processor() or platform.machine()},
                                                 indent=2) + "\n")


if __name__ == "__main__":
    main()

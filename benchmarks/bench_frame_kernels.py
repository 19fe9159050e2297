"""Per-frame cost of a dataset frame pair over consecutive frames of one map, with the render kernels
shared across frames (render/structure.py) and without: CPU-s per stage, kernels compiled / cache
hits, RSS.

    python benchmarks/bench_frame_kernels.py                           # 160 and 320 px windows, 8 frames
    python benchmarks/bench_frame_kernels.py --sizes 64 --spp 4 --frames 30 --map highway --out rss.json
    python benchmarks/bench_frame_kernels.py --map highway --sizes 160 --frames 1,2+warm   # one structure

The pair is configs/reproduce_cpu_data.toml's: the 640 px centre crop of the rig's 1920x1080 frame
rendered at ``--sizes`` px, ldsampler 16 spp + the joint ego trace at 4 per lamp, scene lights
denoised, HB + checker1.0 (``--pattern``), ground truth; no file writing (its encoding runs on the
dataset's I/O thread). Each configuration runs in its own process, with its own empty drjit disk
cache (HOME points at a fresh folder): a dataset's frames are new scenes, so a kernel compiled for
one is never on disk for the next unless the structure is shared. Runs alternate (bare, shared,
bare, shared, ...) so both see the same load on a shared machine; CPU-s is ``time.process_time``
(all drjit threads). Ratios come from the same run. Writes benchmarks/results/frame_kernels.json.
"""
import argparse
import json
import os
import platform
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path[:0] = [str(ROOT), str(ROOT / "benchmarks")]
import options  # noqa: E402
from ledsim.dataset.recycling import rss_mb  # noqa: E402


def frame_cost(rig, lamps, settings, map_name: str, index: int, pattern: str) -> dict:
    """One pair of frame ``index``: CPU-s per stage and the kernels it launched."""
    from ledsim.headlight import parse_illumination
    from ledsim.render import SceneRenderer
    from ledsim.render.variant import kernel_counts, kernels_between
    from ledsim.scenes import generate_frame

    k0, c = kernel_counts(), [time.process_time()]
    spec = generate_frame(map_name, 0, index)
    c.append(time.process_time())
    r = SceneRenderer(spec, rig, settings, lamps=lamps)
    c.append(time.process_time())
    r.ground_truth()
    c.append(time.process_time())
    illuminations = [parse_illumination(s) for s in ("hb", pattern)]
    r.plan(illuminations)
    r.scene_lights_image()
    c.append(time.process_time())
    for ill in illuminations:
        r.render(ill)
    c.append(time.process_time())
    names = ("generate", "load", "ground_truth", "scene_lights", "ego")
    return {"cpu_s": c[-1] - c[0], "stage_cpu_s": {n: round(b - a, 4) for n, a, b in zip(names, c, c[1:])},
            "kernels": kernels_between(k0, kernel_counts()), "rss_mb": round(rss_mb(), 1)}


def child(map_name: str, size: int, frames: str, share: bool, spp: int, pattern: str) -> dict:
    """``frames``: a count (frames 0..n-1) or "i,j,...+warm": those frames, with every one's
    materials made before the first (a worker that has met the map's materials)."""
    import gc

    from ledsim.render import RigLamps
    from ledsim.render.renderer import RenderSettings
    from ledsim.render.variant import choose_variant
    from ledsim.render.window import Window
    from ledsim.rig import Rig

    choose_variant(None)
    rig = Rig.load("nsdd")
    lamps = RigLamps(rig)    # built once per dataset worker: not counted
    window = Window.make(640, size, rig.camera.width, rig.camera.height)
    settings = RenderSettings(spp=spp, window=window, ambient_lux=0.5, denoise="scene-lights", share_kernels=share)
    indices = [int(i) for i in frames.removesuffix("+warm").split(",")] if "," in frames else range(int(frames))
    if frames.endswith("+warm"):
        from ledsim.render.scene import warm_materials
        from ledsim.scenes import generate_frame

        warm_materials(settings.variant or choose_variant(None)[0],
                       [s.material for i in indices for s in generate_frame(map_name, 0, i).shapes])
    rows = []
    for index in indices:
        rows.append(frame_cost(rig, lamps, settings, map_name, index, pattern))
        gc.collect()   # as a worker between frames: the last frame's scene is gone
        rows[-1]["rss_after_mb"] = round(rss_mb(), 1)
    return {"frames": rows}


def _mean(rows: list[dict], key) -> float | None:
    return round(sum(key(r) for r in rows) / len(rows), 3) if rows else None


def summarise(rows: list[dict]) -> dict:
    """First frame, later frames, and the later frames that compiled no kernel (the cost once a
    structure has been seen: what a long run converges to)."""
    later = rows[1:] or rows
    reused = [r for r in later if r["kernels"]["compiled"] == 0]
    rss = [r["rss_after_mb"] for r in rows]
    return {"first_cpu_s": round(rows[0]["cpu_s"], 3), "later_mean_cpu_s": _mean(later, lambda r: r["cpu_s"]),
            "later_compiled_per_frame": _mean(later, lambda r: r["kernels"]["compiled"]),
            "later_cache_hits_per_frame": _mean(later, lambda r: r["kernels"]["cache_hits"]),
            "frames_compiling_nothing": len(reused), "reused_mean_cpu_s": _mean(reused, lambda r: r["cpu_s"]),
            "reused_stage_cpu_s": {k: _mean(reused, lambda r: r["stage_cpu_s"][k]) for k in later[0]["stage_cpu_s"]},
            "rss_growth_mb_per_frame": round((rss[-1] - rss[0]) / max(len(rss) - 1, 1), 2)}


def structures(map_name: str, frames: int) -> dict:
    """How many distinct kernel structures the first ``frames`` frames of a map have (generation only)."""
    from ledsim.render.structure import kernel_structure
    from ledsim.scenes import generate_frame

    seen = {kernel_structure(generate_frame(map_name, 0, k)) for k in range(frames)}
    return {"map": map_name, "frames": frames, "structures": len(seen)}


def build_parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--map", type=options.map_name, default="urban_grid")
    ap.add_argument("--sizes", type=options.int_list, default="160,320", help="window sizes (px) of the 640 px crop")
    ap.add_argument("--frames", type=options.frame_selection, default="8",
                    help='a count, or frames "i,j,..." (+warm: their materials made first)')
    ap.add_argument("--spp", type=options.positive_int, default=16)
    ap.add_argument("--pattern", type=options.illumination, default="checker1.0")
    ap.add_argument("--repeats", type=options.positive_int, default=1, help="alternating bare / shared runs per size")
    ap.add_argument("--out", default=str(ROOT / "benchmarks" / "results" / "frame_kernels.json"))
    ap.add_argument("--child", nargs=6, help=argparse.SUPPRESS)
    ap.add_argument("--structures", type=options.positive_int, default=0, metavar="N",
                    help="only count the distinct kernel structures of the first N frames of --map")
    return ap


def main():
    args = build_parser().parse_args()
    if args.structures:
        print(json.dumps(structures(args.map, args.structures)))
        return
    if args.child:
        m, size, frames, share, spp, pattern = args.child
        print(json.dumps(child(m, int(size), frames, share == "1", int(spp), pattern)))
        return
    runs = []
    for size in map(str, args.sizes):   # argparse types a string default too
        for rep in range(args.repeats):
            for share in ("0", "1"):
                with tempfile.TemporaryDirectory(prefix="ledsim-drjit-home-") as home:
                    # a fresh drjit disk cache (~/.drjit); ledsim's variant probe cache stays where it is
                    env = dict(os.environ, HOME=home, PYTHONPATH=str(ROOT),
                               XDG_CACHE_HOME=os.environ.get("XDG_CACHE_HOME", str(Path.home() / ".cache")))
                    out = subprocess.run([sys.executable, __file__, "--child", args.map, size, str(args.frames), share,
                                          str(args.spp), args.pattern], capture_output=True, text=True, env=env, cwd=ROOT)
                if out.returncode:
                    sys.exit(f"child failed: {out.stderr.strip().splitlines()[-1:]}")
                rows = json.loads(out.stdout.strip().splitlines()[-1])["frames"]
                run = {"size": int(size), "repeat": rep, "shared_kernels": share == "1", **summarise(rows), "frames": rows}
                runs.append(run)
                write_results(args, runs)   # after every run: a long run cut short keeps what it measured
                print(f"window 640->{size} {'shared' if run['shared_kernels'] else 'bare  '}  first {run['first_cpu_s']:.2f} "
                      f"CPU-s, later {run['later_mean_cpu_s']:.2f} CPU-s/pair, {run['later_compiled_per_frame']:.2f} "
                      f"kernels compiled/frame, {run['frames_compiling_nothing']} frames compiled nothing "
                      f"({run['reused_mean_cpu_s']} CPU-s/pair), RSS {run['rss_growth_mb_per_frame']:+.2f} MB/frame", flush=True)
    print("shared / bare CPU-s per later pair:", write_results(args, runs))


def write_results(args, runs: list[dict]) -> dict:
    """Write the runs so far and the ratios of the sizes measured both ways; returns the ratios."""
    ratios = {}
    for size in sorted({r["size"] for r in runs}):
        mean = {s: [r["later_mean_cpu_s"] for r in runs if r["size"] == size and r["shared_kernels"] == s]
                for s in (False, True)}
        if mean[False] and mean[True]:
            ratios[str(size)] = round(sum(mean[True]) / sum(mean[False]), 3)
    Path(args.out).write_text(json.dumps({"settings": {k: v for k, v in vars(args).items() if k != "child"},
                                          "shared_over_bare_cpu": ratios, "load_average": os.getloadavg(),
                                          "machine": platform.processor() or platform.machine(), "runs": runs},
                                         indent=2) + "\n")
    return ratios


if __name__ == "__main__":
    main()

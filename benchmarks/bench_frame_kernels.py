"""Per-frame cost of a dataset frame pair over consecutive frames of one map, with the render kernels
shared across frames (render/structure.py) and without: CPU-s per stage, kernels compiled / cache
hits, RSS.

    python benchmarks/bench_frame_kernels.py                           # 160 and 320 px windows, 8 frames
    python benchmarks/bench_frame_kernels.py --sizes 64 --spp 4 --frames 30 --map highway --out rss.json
    python benchmarks/bench_frame_kernels.py --map highway --sizes 160 --frames 1,2+warm   # one structure
    python benchmarks/bench_frame_kernels.py --sizes 160 --frames 2,3,6,7+warm --shared-only --against 193c695 \
        --repeats 2 --profile --out benchmarks/results/frame_kernels_urban_160.json   # this tree vs a commit

The pair is configs/reproduce_cpu_data.toml's: the 640 px centre crop of the rig's 1920x1080 frame
rendered at ``--sizes`` px, ldsampler 16 spp + the joint ego trace at 4 per lamp, scene lights
denoised, HB + checker1.0 (``--pattern``), ground truth; no file writing (its encoding runs on the
dataset's I/O thread). Each configuration runs in its own process, with its own empty drjit disk
cache (HOME points at a fresh folder): a dataset's frames are new scenes, so a kernel compiled for
one is never on disk for the next unless the structure is shared. Runs alternate (bare, shared,
bare, shared, ...) so both see the same load on a shared machine; CPU-s is ``time.process_time``
(all drjit threads). Ratios come from the same run. Writes benchmarks/results/frame_kernels.json.

``--against COMMIT`` runs every configuration also in that commit's tree (``git archive`` into a
temporary folder; this file's child code, the commit's ledsim), before and now alternating, their
order swapped every repeat, and reports now / before. ``--profile``: the last frame of a run
carries where its CPU went - drjit's kernel history per stage (the kernels' execution and
code-generation wall ms; the rest of a stage is Python and drjit's tracing) and cProfile's top
functions by cumulative time (the profiler's overhead included: read them as shares) - and is
left out of the means.
"""
import argparse
import cProfile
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

PROFILE_TOP = 30   # functions kept per profiled frame


def frame_cost(rig, lamps, settings, map_name: str, index: int, pattern: str, history: bool = False) -> dict:
    """One pair of frame ``index``: CPU-s per stage and the kernels it launched; ``history``: also
    each stage's kernel execution / code-generation wall ms (drjit's kernel history, switched on)."""
    from ledsim.headlight import parse_illumination
    from ledsim.render import SceneRenderer
    from ledsim.render.variant import kernel_counts, kernels_between
    from ledsim.scenes import generate_frame

    k0, c, kernel_ms = kernel_counts(), [time.process_time()], []

    def stage_done():
        c.append(time.process_time())
        if history:
            kernel_ms.append(kernel_history_ms())

    spec = generate_frame(map_name, 0, index)
    stage_done()
    r = SceneRenderer(spec, rig, settings, lamps=lamps)
    stage_done()
    r.ground_truth()
    stage_done()
    illuminations = [parse_illumination(s) for s in ("hb", pattern)]
    r.plan(illuminations)
    r.scene_lights_image()
    stage_done()
    for ill in illuminations:
        r.render(ill)
    stage_done()
    names = ("generate", "load", "ground_truth", "scene_lights", "ego")
    row = {"cpu_s": c[-1] - c[0], "stage_cpu_s": {n: round(b - a, 4) for n, a, b in zip(names, c, c[1:])},
           "kernels": kernels_between(k0, kernel_counts()), "rss_mb": round(rss_mb(), 1)}
    if history:
        row["stage_kernel_ms"] = dict(zip(names, kernel_ms))
    return row


def kernel_history_ms() -> dict:
    """Wall ms of the kernels launched since the last call (drjit's kernel history, which this
    empties): executing them and generating their code (a cache hit still hashes its code)."""
    import drjit as dr   # with Mitsuba: loaded only where a render runs

    entries = dr.kernel_history()
    return {key: round(sum(e.get(key) or 0.0 for e in entries), 2) for key in ("execution_time", "codegen_time")}


def top_functions(profile: cProfile.Profile) -> list[dict]:
    """The profiled functions with the most cumulative time: where a frame's CPU went."""
    import pstats

    stats = pstats.Stats(profile).stats
    rows = sorted(stats.items(), key=lambda kv: -kv[1][3])[:PROFILE_TOP]
    return [{"function": f"{Path(file).name}:{line}({name})", "calls": nc, "tottime_s": round(tt, 4),
             "cumtime_s": round(ct, 4)} for (file, line, name), (_, nc, tt, ct, _) in rows]


def child(map_name: str, size: int, frames: str, share: bool, spp: int, pattern: str, profile: bool = False) -> dict:
    """``frames``: a count (frames 0..n-1) or "i,j,...+warm": those frames, with every one's
    materials made before the first (a worker that has met the map's materials). ``profile``:
    kernel history and cProfile of the last frame (of two or more)."""
    import gc

    import drjit as dr   # with Mitsuba: loaded only where a render runs

    import ledsim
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
    for k, index in enumerate(indices):
        profiled = profile and k == len(indices) - 1 > 0
        if profiled:
            dr.set_flag(dr.JitFlag.KernelHistory, True)
            kernel_history_ms()   # empty it: this frame's kernels only
            prof = cProfile.Profile()
            prof.enable()
        rows.append(frame_cost(rig, lamps, settings, map_name, index, pattern, history=profiled))
        if profiled:
            prof.disable()
            dr.set_flag(dr.JitFlag.KernelHistory, False)
            rows[-1]["profile"] = top_functions(prof)
        gc.collect()   # as a worker between frames: the last frame's scene is gone
        rows[-1]["rss_after_mb"] = round(rss_mb(), 1)
    return {"frames": rows, "package": str(Path(ledsim.__file__).resolve().parent)}


def _mean(rows: list[dict], key) -> float | None:
    return round(sum(key(r) for r in rows) / len(rows), 3) if rows else None


def summarise(rows: list[dict]) -> dict:
    """First frame, later frames, and the later frames that compiled no kernel (the cost once a
    structure has been seen: what a long run converges to); a profiled frame is left out."""
    later = [r for r in rows[1:] if "profile" not in r] or rows[1:] or rows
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
    ap.add_argument("--shared-only", action="store_true", help="only the padded runs (share_kernels, the default)")
    ap.add_argument("--against", metavar="COMMIT", help="also run every configuration in this commit's tree")
    ap.add_argument("--profile", action="store_true", help="kernel history and cProfile of each run's last frame")
    ap.add_argument("--out", default=str(ROOT / "benchmarks" / "results" / "frame_kernels.json"))
    ap.add_argument("--child", nargs=7, help=argparse.SUPPRESS)
    ap.add_argument("--structures", type=options.positive_int, default=0, metavar="N",
                    help="only count the distinct kernel structures of the first N frames of --map")
    return ap


def run_child(tree: Path, args, size: str, share: str) -> list[dict]:
    """One configuration in its own process, ledsim imported from ``tree``, with an empty drjit
    disk cache; its frames' rows."""
    with tempfile.TemporaryDirectory(prefix="ledsim-drjit-home-") as home:
        # a fresh drjit disk cache (~/.drjit); ledsim's variant probe cache stays where it is
        env = dict(os.environ, HOME=home, PYTHONPATH=str(tree), PYTHONDONTWRITEBYTECODE="1",
                   XDG_CACHE_HOME=os.environ.get("XDG_CACHE_HOME", str(Path.home() / ".cache")))
        out = subprocess.run([sys.executable, str(Path(__file__).resolve()), "--child", args.map, size,
                              str(args.frames), share, str(args.spp), args.pattern, "1" if args.profile else "0"],
                             capture_output=True, text=True, env=env, cwd=tree)
    if out.returncode:
        sys.exit(f"child failed: {out.stderr.strip().splitlines()[-1:]}")
    measured = json.loads(out.stdout.strip().splitlines()[-1])
    if not Path(measured["package"]).is_relative_to(tree.resolve()):
        sys.exit(f"the child imported ledsim from {measured['package']}, not from {tree}")
    return measured["frames"]


def measure(args, trees: dict) -> list[dict]:
    """Every size x repeat x sharing, in each tree, alternating (the trees' order swapped every repeat)."""
    runs = []
    for size in map(str, args.sizes):   # argparse types a string default too
        for rep in range(args.repeats):
            for share in ("1",) if args.shared_only else ("0", "1"):
                for name in list(trees)[:: 1 if rep % 2 == 0 else -1]:
                    rows = run_child(trees[name], args, size, share)
                    run = {"size": int(size), "repeat": rep, "tree": name, "shared_kernels": share == "1",
                           **summarise(rows), "frames": rows}
                    runs.append(run)
                    write_results(args, runs)   # after every run: a long run cut short keeps what it measured
                    print(f"window 640->{size} {name:6s} {'shared' if run['shared_kernels'] else 'bare  '}  first "
                          f"{run['first_cpu_s']:.2f} CPU-s, later {run['later_mean_cpu_s']:.2f} CPU-s/pair, "
                          f"{run['later_compiled_per_frame']:.2f} kernels compiled/frame, "
                          f"{run['frames_compiling_nothing']} frames compiled nothing ({run['reused_mean_cpu_s']} "
                          f"CPU-s/pair), RSS {run['rss_growth_mb_per_frame']:+.2f} MB/frame", flush=True)
    return runs


def main():
    args = build_parser().parse_args()
    if args.structures:
        print(json.dumps(structures(args.map, args.structures)))
        return
    if args.child:
        m, size, frames, share, spp, pattern, profile = args.child
        print(json.dumps(child(m, int(size), frames, share == "1", int(spp), pattern, profile == "1")))
        return
    with tempfile.TemporaryDirectory(prefix="ledsim-bench-kernels-") as tmp:
        trees = {"now": ROOT}
        if args.against:
            trees["before"] = Path(tmp)
            archive = subprocess.run(["git", "-C", str(ROOT), "archive", args.against], capture_output=True)
            if archive.returncode:
                build_parser().error(f"--against: git archive {args.against} failed: "
                                     f"{archive.stderr.decode().strip().splitlines()[-1:]}")
            subprocess.run(["tar", "-x", "-C", tmp], input=archive.stdout, check=True)
        runs = measure(args, trees)
    print("ratios:", json.dumps(write_results(args, runs)))


def _sum_of(runs: list[dict], key: str) -> float | None:
    values = [r[key] for r in runs if r[key] is not None]
    return sum(values) if len(values) == len(runs) and runs else None


def write_results(args, runs: list[dict]) -> dict:
    """Write the runs so far and the ratios measured both ways (shared / bare of this tree, now /
    before for each sharing); returns the ratios."""
    ratios = {}
    for size in sorted({r["size"] for r in runs}):
        def pick(tree, shared):
            return [r for r in runs if r["size"] == size and r["tree"] == tree and r["shared_kernels"] == shared]
        bare, shared = _sum_of(pick("now", False), "later_mean_cpu_s"), _sum_of(pick("now", True), "later_mean_cpu_s")
        if bare and shared:
            ratios[f"{size}_shared_over_bare"] = round(shared / bare, 3)
        for sharing, tag in ((False, "bare"), (True, "shared")):
            for key in ("later_mean_cpu_s", "reused_mean_cpu_s"):
                now, before = _sum_of(pick("now", sharing), key), _sum_of(pick("before", sharing), key)
                if now and before:
                    ratios[f"{size}_{tag}_{key.split('_')[0]}_now_over_before"] = round(now / before, 3)
    Path(args.out).write_text(json.dumps({"settings": {k: v for k, v in vars(args).items() if k != "child"},
                                          "ratios": ratios, "load_average": os.getloadavg(),
                                          "machine": platform.processor() or platform.machine(), "runs": runs},
                                         indent=2) + "\n")
    return ratios


if __name__ == "__main__":
    main()

"""CPU-s of a dataset frame's glare reports (every road user's eye under each illumination of the
pair), this tree against an earlier commit, measured in one run.

    python benchmarks/bench_glare.py                                  # urban_grid, 1 + 4 frames, 3 rounds
    python benchmarks/bench_glare.py --map highway --frames 8 --rounds 2 --against feaeb09

The earlier commit (``--against``, default the last one before the glare was vectorised) is
checked out with ``git archive`` into a temporary folder. Each round runs one child process per
tree, alternating which goes first, so both see the same load on a shared machine; the ratio
comes from the same run. A child loads the rig's lamps once (as a dataset worker), then per
frame of ``--map`` builds the frame's scene (not counted) and times ``frame_glare`` for each
illumination (``time.process_time``: every thread of the process). Its first frame is reported
apart (the shadow-ray kernel compiles there); the per-frame figures are of the frames after it.
Writes benchmarks/results/glare.json.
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

BEFORE = "feaeb09"   # the last commit with the per-eye, per-lamp glare


def child(map_name: str, frames: int, size: int, illuminations: list[str]) -> dict:
    """In the tree on sys.path: CPU-s and wall s of each frame's glare reports."""
    from ledsim.headlight import parse_illumination
    from ledsim.render import RigLamps, SceneRenderer
    from ledsim.render.renderer import RenderSettings
    from ledsim.render.road_users import frame_glare
    from ledsim.render.variant import choose_variant
    from ledsim.render.window import Window
    from ledsim.rig import Rig
    from ledsim.scenes import generate_frame

    choose_variant(None)
    rig = Rig.load("nsdd")
    lamps = RigLamps(rig)
    settings = RenderSettings(spp=16, window=Window.make(640, size, rig.camera.width, rig.camera.height),
                              ambient_lux=0.5, denoise="scene-lights")
    ills = [parse_illumination(s) for s in illuminations]
    rows = []
    for index in range(frames + 1):
        renderer = SceneRenderer(generate_frame(map_name, 0, index), rig, settings, lamps=lamps)
        renderer.lamp_to_world   # the scene is loaded and its lamps placed before the clock starts
        cpu, wall = time.process_time(), time.perf_counter()
        eyes = [len(frame_glare(renderer, ill)["eyes"]) for ill in ills]
        rows.append({"index": index, "cpu_s": round(time.process_time() - cpu, 4),
                     "wall_s": round(time.perf_counter() - wall, 4), "eyes": eyes[0]})
    import ledsim

    return {"frames": rows, "package": str(Path(ledsim.__file__).resolve().parent)}


def run_tree(tree: Path, args) -> dict:
    env = dict(os.environ, PYTHONPATH=str(tree), PYTHONDONTWRITEBYTECODE="1")
    out = subprocess.run([sys.executable, str(Path(__file__).resolve()), "--child", args.map, str(args.frames),
                          str(args.size), ",".join(args.illuminations)],
                         capture_output=True, text=True, env=env, cwd=tree, timeout=1800)
    if out.returncode:
        sys.exit(f"child in {tree} failed: {out.stderr.strip().splitlines()[-1:]}")
    measured = json.loads(out.stdout.strip().splitlines()[-1])
    if not Path(measured["package"]).is_relative_to(tree.resolve()):
        sys.exit(f"the child imported ledsim from {measured['package']}, not from {tree}")
    rows = measured["frames"]
    later = rows[1:]
    return {"first_cpu_s": rows[0]["cpu_s"], "cpu_s_per_frame": round(sum(r["cpu_s"] for r in later) / len(later), 4),
            "wall_s_per_frame": round(sum(r["wall_s"] for r in later) / len(later), 4), "frames": rows}


def summary(runs: list[dict]) -> dict:
    mean = {tree: sum(r["cpu_s_per_frame"] for r in runs if r["tree"] == tree) / max(1, sum(r["tree"] == tree for r in runs))
            for tree in ("before", "now")}
    first = {tree: sum(r["first_cpu_s"] for r in runs if r["tree"] == tree) for tree in ("before", "now")}
    return {"cpu_s_per_frame": {k: round(v, 4) for k, v in mean.items()},
            "before_over_now_cpu": round(mean["before"] / mean["now"], 2) if mean["now"] else None,
            "first_frame_before_over_now_cpu": round(first["before"] / first["now"], 2) if first["now"] else None}


def build_parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--map", type=options.map_name, default="urban_grid")
    ap.add_argument("--frames", type=options.positive_int, default=4, help="frames timed after the first (1..N)")
    ap.add_argument("--size", type=options.positive_int, default=160, help="window size (px) of the 640 px crop")
    ap.add_argument("--illuminations", type=options.illuminations, default=["hb", "checker1.0"])
    ap.add_argument("--rounds", type=options.positive_int, default=3)
    ap.add_argument("--against", default=BEFORE, help="the commit to compare with")
    ap.add_argument("--out", default=str(ROOT / "benchmarks" / "results" / "glare.json"))
    ap.add_argument("--child", nargs=4, help=argparse.SUPPRESS)
    return ap


def main():
    args = build_parser().parse_args()
    if args.child:
        m, frames, size, ills = args.child
        print(json.dumps(child(m, int(frames), int(size), ills.split(","))))
        return
    runs = []
    with tempfile.TemporaryDirectory(prefix="ledsim-bench-glare-") as tmp:
        before = Path(tmp)
        archive = subprocess.run(["git", "-C", str(ROOT), "archive", args.against], capture_output=True, check=True)
        subprocess.run(["tar", "-x", "-C", str(before)], input=archive.stdout, check=True)
        for rnd in range(args.rounds):
            order = [("before", before), ("now", ROOT)][:: 1 if rnd % 2 == 0 else -1]
            for name, tree in order:
                runs.append({"tree": name, "round": rnd, **run_tree(tree, args)})
                print(f"round {rnd} {name:6s}: {runs[-1]['cpu_s_per_frame']:.4f} CPU-s/frame "
                      f"(first frame {runs[-1]['first_cpu_s']:.3f})", flush=True)
    result = {"settings": {k: v for k, v in vars(args).items() if k != "child"}, **summary(runs),
              "load_average": os.getloadavg(), "machine": platform.processor() or platform.machine(), "runs": runs}
    Path(args.out).write_text(json.dumps(result, indent=2) + "\n")
    print(json.dumps({k: result[k] for k in ("cpu_s_per_frame", "before_over_now_cpu", "first_frame_before_over_now_cpu")}))


if __name__ == "__main__":
    main()

"""CPU-s of a later dataset frame's scene generation and load, with issue 24's two set-up cuts and
without them, interleaved frame by frame in one process.

    python benchmarks/bench_frame_setup.py                        # urban_grid frames 3, 6, 7 after 2, 2 rounds
    python benchmarks/bench_frame_setup.py --map highway --frames 5,7 --first 1 --rounds 3

"before" fills every mesh through Mitsuba's parameter map (``mi.traverse`` + ``update()``,
tests/ledsim_testing.fill_mesh_by_traverse) and builds the street furniture anew (its cache
emptied before each frame); "now" is this tree (``render/scene.fill_mesh``, the furniture built
once per process). Both load the frame padded (``share_kernels``, the default) into the 160 px
window of configs/reproduce_cpu_data.toml's pair; the renders, which neither cut touches, are not
run. ``--first``: a frame of the same structure loaded once before (its loader kernels compile
there). Each frame is measured in both variants, their order swapped from frame to frame, so both
see the same load on a shared machine; CPU-s is ``time.process_time`` (every thread). Writes
benchmarks/results/frame_setup.json.
"""
import argparse
import gc
import json
import os
import platform
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path[:0] = [str(ROOT), str(ROOT / "benchmarks"), str(ROOT / "tests")]
import options  # noqa: E402
from ledsim.render.scene import fill_mesh as FILL_MESH  # noqa: E402  (this tree's: set_up swaps it)
from ledsim_testing import fill_mesh_by_traverse  # noqa: E402

VARIANTS = ("before", "now")


def set_up(map_name: str, index: int, variant: str, rig, lamps, settings) -> dict:
    """One frame's generation and load in ``variant``: CPU-s of each."""
    from ledsim.render import SceneRenderer
    from ledsim.render import scene as render_scene
    from ledsim.scenes import frame as scene_frame

    render_scene.fill_mesh = fill_mesh_by_traverse if variant == "before" else FILL_MESH
    if variant == "before":
        scene_frame._street_light.cache_clear()
        scene_frame._utility_pole.cache_clear()
    c0 = time.process_time()
    spec = scene_frame.generate_frame(map_name, 0, index)
    c1 = time.process_time()
    renderer = SceneRenderer(spec, rig, settings, lamps=lamps)
    c2 = time.process_time()
    del renderer
    gc.collect()
    return {"index": index, "variant": variant, "generate_cpu_s": round(c1 - c0, 4), "load_cpu_s": round(c2 - c1, 4)}


def measure(args) -> list[dict]:
    from ledsim.render import RigLamps
    from ledsim.render.renderer import RenderSettings
    from ledsim.render.variant import choose_variant
    from ledsim.render.window import Window
    from ledsim.rig import Rig

    choose_variant(None)
    rig = Rig.load("nsdd")
    lamps = RigLamps(rig)
    settings = RenderSettings(spp=16, window=Window.make(640, 160, rig.camera.width, rig.camera.height),
                              ambient_lux=0.5, denoise="scene-lights")
    set_up(args.map, args.first, "now", rig, lamps, settings)   # materials, loader kernels: not counted
    rows, k = [], 0
    for rnd in range(args.rounds):
        for index in args.frames:
            for variant in VARIANTS[:: 1 if k % 2 == 0 else -1]:
                rows.append({"round": rnd, **set_up(args.map, index, variant, rig, lamps, settings)})
            k += 1
    return rows


def summary(rows: list[dict]) -> dict:
    mean = {v: {key: round(sum(r[key] for r in rows if r["variant"] == v) / sum(r["variant"] == v for r in rows), 4)
                for key in ("generate_cpu_s", "load_cpu_s")} for v in VARIANTS}
    total = {v: mean[v]["generate_cpu_s"] + mean[v]["load_cpu_s"] for v in VARIANTS}
    return {"mean": mean, "now_over_before": {key: round(mean["now"][key] / mean["before"][key], 3)
                                              for key in ("generate_cpu_s", "load_cpu_s")},
            "saved_cpu_s_per_frame": round(total["before"] - total["now"], 4)}


def build_parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--map", type=options.map_name, default="urban_grid")
    ap.add_argument("--frames", type=options.int_list, default="3,6,7", help="frames measured")
    ap.add_argument("--first", type=options.frame_index, default=2, help="a frame of their structure, loaded first (not counted)")
    ap.add_argument("--rounds", type=options.positive_int, default=2)
    ap.add_argument("--out", default=str(ROOT / "benchmarks" / "results" / "frame_setup.json"))
    return ap


def main():
    args = build_parser().parse_args()
    rows = measure(args)
    result = {"settings": vars(args), **summary(rows), "load_average": os.getloadavg(),
              "machine": platform.processor() or platform.machine(), "rows": rows}
    Path(args.out).write_text(json.dumps(result, indent=2) + "\n")
    print(json.dumps({k: result[k] for k in ("mean", "now_over_before", "saved_cpu_s_per_frame")}))


if __name__ == "__main__":
    main()

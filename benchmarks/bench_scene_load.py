#!/usr/bin/env python3
"""The dataset's per-frame load stage: the old disk round trip vs the in-memory scene description.

    .venv/bin/python benchmarks/bench_scene_load.py [--frames 6] [--repeats 2]

For each procedural frame, both ways of getting from (map, seed, index) to a loaded renderer, one
right after the other (so a busy machine slows both alike):

* ``disk`` (before the SceneSpec): generate the scene, write XML + PLY + labels.json, hash the XML,
  read labels.json back for its objects, then ``mi.load_file`` the XML (sidecar read again) and
  assemble it with the rig;
* ``memory`` (now, ``ledsim.dataset.frame_scene``): generate the scene, hash its XML text, and
  ``mi.load_dict`` it with meshes from the arrays.

Both include the scene generation (the same for both) and ``scene_s`` reports it alone. The lamp
textures are built once, as a dataset worker does. Reported: per-frame seconds (median over
frames of the per-frame median over repeats), the ratio disk / memory per frame (median, min,
max) and the load average; results go to benchmarks/results/bench_scene_load.json.
"""
from __future__ import annotations

import argparse
import json
import os
import platform
import statistics
import sys
import tempfile
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))
os.environ.setdefault("DRJIT_LIBLLVM_PATH", "/usr/lib/x86_64-linux-gnu/libLLVM-19.so")

FRAMES = [("urban_grid", 0), ("suburban", 0), ("rural", 0), ("highway", 0), ("old_town", 0), ("urban_grid", 1),
          ("suburban", 1), ("rural", 1), ("highway", 1), ("old_town", 1)]


def load_from_disk(map_name, index, rig, settings, lamps, tmp: Path):
    from ledsim.io.files import file_sha256
    from ledsim.render import SceneRenderer
    from ledsim.scenes.export import write_frame
    from ledsim.scenes.frame import generate_frame

    xml = write_frame(generate_frame(map_name, 0, index), tmp / f"{map_name}-{index}")
    json.loads(xml.with_name(xml.stem + ".labels.json").read_text(encoding="utf-8"))["objects"]
    file_sha256(xml)
    return SceneRenderer(xml, rig, settings, lamps=lamps)


def load_in_memory(map_name, index, rig, settings, lamps):
    from ledsim.render import SceneRenderer
    from ledsim.scenes.export import scene_digest
    from ledsim.scenes.frame import generate_frame

    spec = generate_frame(map_name, 0, index)
    scene_digest(spec)
    return SceneRenderer(spec, rig, settings, lamps=lamps)


def _timed(fn, *args) -> float:
    t0 = time.perf_counter()
    fn(*args)
    return time.perf_counter() - t0


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--frames", type=int, default=6)
    ap.add_argument("--repeats", type=int, default=2)
    ap.add_argument("--out", default=str(REPO / "benchmarks" / "results" / "bench_scene_load.json"))
    args = ap.parse_args(argv)

    from ledsim.render import RigLamps
    from ledsim.render.renderer import RenderSettings
    from ledsim.rig import Rig
    from ledsim.scenes.frame import generate_frame

    rig = Rig.load().with_camera(width=64, height=36)
    settings = RenderSettings(spp=1)
    lamps = RigLamps(rig)
    frames = FRAMES[:args.frames]
    load0 = os.getloadavg()
    with tempfile.TemporaryDirectory() as tmp:
        load_in_memory(*frames[0], rig, settings, lamps)          # warm-up: plugins, maps, textures
        load_from_disk(*frames[0], rig, settings, lamps, Path(tmp))
        rows = []
        for map_name, index in frames:
            disk, memory, scene = [], [], []
            for _ in range(args.repeats):
                disk.append(_timed(load_from_disk, map_name, index, rig, settings, lamps, Path(tmp)))
                memory.append(_timed(load_in_memory, map_name, index, rig, settings, lamps))
                scene.append(_timed(generate_frame, map_name, 0, index))
            row = {"frame": f"{map_name}#{index}", "shapes": len(generate_frame(map_name, 0, index).shapes),
                   "disk_s": round(statistics.median(disk), 3), "memory_s": round(statistics.median(memory), 3),
                   "scene_s": round(statistics.median(scene), 3)}
            row["ratio"] = round(row["disk_s"] / row["memory_s"], 3)
            rows.append(row)
            print(json.dumps(row), flush=True)
    ratios = [r["ratio"] for r in rows]
    summary = {"frames": rows, "repeats": args.repeats,
               "disk_s": round(statistics.median(r["disk_s"] for r in rows), 3),
               "memory_s": round(statistics.median(r["memory_s"] for r in rows), 3),
               "scene_s": round(statistics.median(r["scene_s"] for r in rows), 3),
               "ratio_median": round(statistics.median(ratios), 3), "ratio_min": min(ratios), "ratio_max": max(ratios),
               "loadavg_before": [round(x, 2) for x in load0], "loadavg_after": [round(x, 2) for x in os.getloadavg()],
               "cpus": os.cpu_count(), "machine": platform.machine()}
    out = Path(args.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(json.dumps(summary, indent=1) + "\n")
    print(json.dumps({k: v for k, v in summary.items() if k != "frames"}))
    return 0


if __name__ == "__main__":
    sys.exit(main())

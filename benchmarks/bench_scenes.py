#!/usr/bin/env python3
"""Scene construction vs render time, per map.

    .venv/bin/python benchmarks/bench_scenes.py [--frames 3] [--width 1920 --height 1080 --spp 32]

For each map: map build (once per process, cached), per-frame construction (generate + write
XML/PLY/labels; mean over --frames frames), and the frame's render time through
``ledsim render --pattern checker0.5 --pattern hb`` (per illumination, as the renderer reports it,
and wall and CPU time of the whole command incl. load and ground truth; the CPU time and the load
average tell whether other processes shared the cores). Goal: construction < 10 % of
render. Results go to benchmarks/results/bench_scenes.json.
"""
from __future__ import annotations

import argparse
import json
import os
import platform
import re
import resource
import subprocess
import sys
import tempfile
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))
os.environ.setdefault("DRJIT_LIBLLVM_PATH", "/usr/lib/x86_64-linux-gnu/libLLVM-19.so")


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--frames", type=int, default=3)
    ap.add_argument("--width", type=int, default=1920)
    ap.add_argument("--height", type=int, default=1080)
    ap.add_argument("--spp", type=int, default=32)
    ap.add_argument("--maps", nargs="*", default=None)
    ap.add_argument("--out", default=str(REPO / "benchmarks" / "results" / "bench_scenes.json"))
    args = ap.parse_args(argv)
    t0 = time.perf_counter()
    from ledsim.scenes import MAP_NAMES, build_map
    from ledsim.scenes.export import write_frame
    from ledsim.scenes.frame import generate_frame
    import_s = time.perf_counter() - t0
    results = {"settings": vars(args), "machine": {"cpus": os.cpu_count(), "python": platform.python_version()},
               "import_s": round(import_s, 3), "maps": {}}
    for name in args.maps or MAP_NAMES:
        t = time.perf_counter()
        build_map(name)
        build_s = time.perf_counter() - t
        gen, wr, sizes = [], [], []
        with tempfile.TemporaryDirectory() as tmp:
            for k in range(args.frames):
                t = time.perf_counter()
                frame = generate_frame(name, 0, k)
                t1 = time.perf_counter()
                xml = write_frame(frame, Path(tmp) / f"f{k}")
                t2 = time.perf_counter()
                gen.append(t1 - t)
                wr.append(t2 - t1)
                sizes.append(sum(p.stat().st_size for p in xml.parent.rglob("*") if p.is_file()))
                if k == 0:
                    stats = {"shapes": len(frame.shapes), "triangles": int(sum(len(s.mesh.faces) for s in frame.shapes)),
                             "objects": len(frame.objects), "lamp_projectors": len(frame.projectors),
                             "area_emitters": sum(s.emission is not None for s in frame.shapes)}
                    first_xml = xml
                    t = time.perf_counter()
                    ru0 = resource.getrusage(resource.RUSAGE_CHILDREN)
                    run = subprocess.run([sys.executable, "-m", "ledsim", "render", str(xml), "--pattern", "checker0.5",
                                          "--pattern", "hb", "--width", str(args.width), "--height", str(args.height),
                                          "--spp", str(args.spp), "--no-preview", "--out", str(Path(tmp) / "render")],
                                         cwd=REPO, capture_output=True, text=True)
                    wall = time.perf_counter() - t
                    ru1 = resource.getrusage(resource.RUSAGE_CHILDREN)
                    render_cpu = (ru1.ru_utime - ru0.ru_utime) + (ru1.ru_stime - ru0.ru_stime)
                    load = os.getloadavg()[0]
                    if run.returncode:
                        raise SystemExit(f"ledsim render failed for {name}: {run.stderr.strip()[-400:]}")
                    per_ill = {m.group(1): float(m.group(2))
                               for m in re.finditer(r"^\s+(\S+)\s+([\d.]+) s render", run.stdout + run.stderr, re.M)}
            del first_xml
        construct = (sum(gen) + sum(wr)) / len(gen)
        render_one = max(per_ill.values()) if per_ill else wall
        results["maps"][name] = {
            "map_build_s": round(build_s, 3), "generate_s": round(sum(gen) / len(gen), 3),
            "write_s": round(sum(wr) / len(wr), 3), "construction_s": round(construct, 3),
            "frame_bytes": int(sum(sizes) / len(sizes)), **stats,
            "render_s_per_illumination": per_ill, "render_command_wall_s": round(wall, 2),
            "render_command_cpu_s": round(render_cpu, 2), "load_average_1min": round(load, 2),
            "construction_over_render": round(construct / render_one, 4),
            "construction_over_frame_render_wall": round(construct / wall, 4),
        }
        r = results["maps"][name]
        print(f"{name:11s} build {build_s:5.2f} s | frame: generate {r['generate_s']:.3f} s + write {r['write_s']:.3f} s "
              f"| render {per_ill} (command wall {wall:.1f} s, cpu {render_cpu:.1f} s, load {load:.1f}) | construction/render {r['construction_over_render']:.1%} "
              f"| {stats['shapes']} shapes, {stats['triangles']} tris, {stats['lamp_projectors']} projectors", flush=True)
    Path(args.out).parent.mkdir(parents=True, exist_ok=True)
    Path(args.out).write_text(json.dumps(results, indent=2) + "\n")
    print(args.out)


if __name__ == "__main__":
    main()

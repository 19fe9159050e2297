"""Time to build the HD module's emitted intensity (pattern + photometry + lens) and its projector texture.

    python benchmarks/bench_headlight.py          # prints a table, writes benchmarks/results/headlight.json

Goal (issue 2): negligible next to a render, well under 0.1 s for the 132x28 module.
"""
import json
import platform
import time
from pathlib import Path

import numpy as np

from ledsim.headlight import HeadlightEmission, module_preset, pattern_matrix
from ledsim.photometry import load_photometry
from ledsim.render.renderer import HDTextureGrid
from ledsim.spectra import lamp_rgb


def best_of(fn, repeat=5):
    times = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        out = fn()
        times.append(time.perf_counter() - t0)
    return min(times), out


def main():
    rgb = lamp_rgb()
    rows = []
    for preset, pattern in (("nsdd", "checker0.5"), ("dmd", "checker0.125")):
        module = module_preset(preset)
        base = load_photometry(module.base_photometry)
        t_pat, control = best_of(lambda: pattern_matrix(pattern, module))
        t_grid, grid = best_of(lambda: HDTextureGrid(module, base, rgb), repeat=3)  # once per scene load
        t_em, emission = best_of(lambda: HeadlightEmission(module, control, base, rgb))
        t_tex, tex = best_of(lambda: grid.texture(emission))
        total = t_pat + t_em + t_tex
        rows.append({"module": preset, "pixels": f"{module.cols}x{module.rows}", "pattern": pattern,
                     "grid_once_s": t_grid, "pattern_s": t_pat, "blur_s": t_em, "texture_s": t_tex,
                     "per_pattern_s": total, "texture": f"{tex.texels.shape[1]}x{tex.texels.shape[0]}"})
    print("per pattern = pattern + blurred matrix + projector texture (lens taps and envelope cached per load)")
    print(f"{'module':<6} {'pixels':>9} {'pattern':>13} {'grid once s':>12} {'pattern s':>10} {'blur s':>8} "
          f"{'texture s':>10} {'per pattern s':>14} {'texture':>10}")
    for r in rows:
        print(f"{r['module']:<6} {r['pixels']:>9} {r['pattern']:>13} {r['grid_once_s']:12.4f} {r['pattern_s']:10.4f} "
              f"{r['blur_s']:8.4f} {r['texture_s']:10.4f} {r['per_pattern_s']:14.4f} {r['texture']:>10}")
    out = Path(__file__).with_name("results") / "headlight.json"
    out.parent.mkdir(exist_ok=True)
    out.write_text(json.dumps({"machine": platform.processor() or platform.machine(), "rows": rows}, indent=2) + "\n")


if __name__ == "__main__":
    main()

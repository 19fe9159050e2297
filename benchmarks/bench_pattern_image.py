"""The differentiable pattern image (led_depth/pattern_image.py): storage per frame, speed, exactness.

    python benchmarks/bench_pattern_image.py                  # the trainer's window 640 -> 160, 16 spp
    python benchmarks/bench_pattern_image.py --size 320 --spp 4

Frames: the demo street and frame 0 of urban_grid (seed 0), the rig's 1920x1080 camera, the nsdd
module. Per frame: the relight capture at ``--spp`` (``capture_hd``: the module's light, every path
vertex), its bytes (4 per lit pixel id + 20 per sample: RGB weight + uv, float32) and the sparse
texel -> pixel matrix built from it (with its transpose, for the gradient); image(P) forward + backward (P a random matrix, loss = the
image's sum times a fixed random map) as images per second, the best of ``--repeats`` timed rounds
of ``--calls`` calls (the machine is shared), one torch thread (``--threads``), per wall second and per CPU second of
the process, and the frame's part
alone (texels -> image, what each further frame of a batch sharing one P costs); the capture's
``.npz`` size; and, as a check in the same run, image(P) against a true render of the same P and
seed (mean bias, max |difference| / max) and at other seeds (mean |difference| over lit pixels
over that of two true renders: 1 = the noise floor). The lens operator (P -> texels) is per module, built once; its size and build time apart.
Writes benchmarks/results/pattern_image.json.
"""
import argparse
import json
import os
import platform
import tempfile
import time
from pathlib import Path

import numpy as np
import torch

from ledsim.headlight import parse_illumination
from ledsim.render import RigLamps, SceneRenderer
from ledsim.render.relight import capture_hd
from ledsim.render.renderer import RenderSettings
from ledsim.render.window import Window
from ledsim.rig import Rig
from ledsim.scenes.frame import generate_frame
from ledsim.spectra import luminance
from led_depth.learned_pattern import write_pattern
from led_depth.pattern_image import LensOperator, PatternCapture, PatternImage

ROOT = Path(__file__).resolve().parents[1]


def per_second(step, repeats: int, calls: int) -> tuple[float, float]:
    """(calls of ``step`` per wall second, per CPU second of this process): each the best of
    ``repeats`` rounds of ``calls`` (a shared machine: the least is the closest to its own)."""
    wall = cpu = float("inf")
    for _ in range(repeats):
        t0, c0 = time.perf_counter(), time.process_time()
        for _ in range(calls):
            step()
        wall = min(wall, (time.perf_counter() - t0) / calls)
        cpu = min(cpu, (time.process_time() - c0) / calls)
    return round(1.0 / wall, 2), round(1.0 / cpu, 2)


def speeds(image, control, repeats: int, calls: int) -> dict:
    """Forward + backward of one frame's image(P), P -> texels included, and of the frame's part
    alone (texels -> image: what each further frame of a batch sharing one P costs)."""
    probe = torch.rand(image.capture.height * image.capture.width * 3, 1, generator=torch.Generator().manual_seed(0))
    texels = image.lens.texels(control).detach().reshape(-1, 1)

    def whole():
        x = control.clone().requires_grad_()
        (image(x).reshape(-1, 1) * probe).sum().backward()

    def frame_only():
        t = texels.clone().requires_grad_()
        (image.matrix(t) * probe).sum().backward()

    (wall, cpu), (wall_frame, cpu_frame) = per_second(whole, repeats, calls), per_second(frame_only, repeats, calls)
    return {"images_per_s": wall, "images_per_cpu_s": cpu,
            "images_per_s_shared_texels": wall_frame, "images_per_cpu_s_shared_texels": cpu_frame}


def noise_floor_ratio(r, lens, control, spec, spp: int) -> float:
    """Mean |image(P) at seed 1 - true render at 2| over the true renders' |3 - 2|, lit pixels."""
    ours = PatternImage(PatternCapture.from_hd_capture(capture_hd(r, spp=spp, seed=1)), lens)(torch.as_tensor(control))
    b, c = (luminance(r.render_ego(parse_illumination(spec), spp=spp, seed=s)) for s in (2, 3))
    lit = b > 0
    return float(np.abs(luminance(ours.numpy()) - b)[lit].mean() / np.abs(c - b)[lit].mean())


def frame_row(name, scene, rig, settings, lamps, lens, control, spec, args) -> dict:
    r = SceneRenderer(scene, rig, settings, lamps=lamps)
    t0 = time.perf_counter()
    capture = PatternCapture.from_hd_capture(capture_hd(r, spp=args.spp))
    capture_s = time.perf_counter() - t0
    t0 = time.perf_counter()
    image = PatternImage(capture, lens)
    build_s = time.perf_counter() - t0
    out = image(torch.as_tensor(control)).numpy()
    true = r.render_ego(parse_illumination(spec), spp=args.spp)
    with tempfile.TemporaryDirectory() as tmp:
        capture.save(Path(tmp) / "capture.npz")
        file_bytes = (Path(tmp) / "capture.npz").stat().st_size
    row = {"frame": name, "pixels": capture.width * capture.height, "lit_pixels": len(capture.pixels),
           "samples": len(capture.uv), "capture_bytes": capture.nbytes, "capture_npz_bytes": file_bytes,
           "matrix_bytes": image.matrix.nbytes, "matrix_entries": image.matrix.nnz, "record_s": round(capture_s, 2),
           "matrix_build_s": round(build_s, 2), **speeds(image, torch.as_tensor(control), args.repeats, args.calls),
           "same_seed_mean_bias": float(luminance(out).mean() / luminance(true).mean() - 1),
           "same_seed_max_abs_diff_over_max": float(np.abs(out - true).max() / true.max()),
           "other_seeds_error_over_noise_floor": round(noise_floor_ratio(r, lens, control, spec, args.spp), 3)}
    print(json.dumps(row))
    return row


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--crop", type=int, default=640)
    ap.add_argument("--size", type=int, default=160)
    ap.add_argument("--spp", type=int, default=16)
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--calls", type=int, default=5)
    ap.add_argument("--out", default=str(ROOT / "benchmarks" / "results" / "pattern_image.json"))
    ap.add_argument("--threads", type=int, default=1, help="torch threads (1: CPU seconds are one core's)")
    args = ap.parse_args()
    torch.set_num_threads(args.threads)
    rig = Rig.load(None)
    window = Window.make(args.crop, args.size, rig.camera.width, rig.camera.height)
    settings = RenderSettings(spp=16, window=window)
    lamps = RigLamps(rig)
    t0 = time.perf_counter()
    lens = LensOperator(lamps)
    lens_s = time.perf_counter() - t0
    control = np.random.default_rng(0).random(lamps.module.shape).astype(np.float32)
    with tempfile.TemporaryDirectory() as tmp:
        spec = write_pattern(Path(tmp) / "random.exr", control, lamps.module)
        frames = [frame_row(name, scene, rig, settings, lamps, lens, control, spec, args)
                  for name, scene in (("demo_street", ROOT / "scenes" / "demo_street.xml"),
                                      ("urban_grid/0", generate_frame("urban_grid", 0, 0)))]
    result = {"command": f"python benchmarks/bench_pattern_image.py --crop {args.crop} --size {args.size} "
                         f"--spp {args.spp}",
              "window": f"{args.crop}:{args.size}", "spp": args.spp, "module": lamps.module.name,
              "lens_operator": {"texture_shape": list(lens.texture_shape), "entries": lens.taps.nnz,
                                "bytes": lens.taps.nbytes, "build_s": round(lens_s, 2)},
              "torch_threads": torch.get_num_threads(), "cpu": platform.processor() or platform.machine(),
              "load_average_1min": round(os.getloadavg()[0], 1), "cpu_cores": os.cpu_count(),
              "frames": frames}
    Path(args.out).write_text(json.dumps(result, indent=2) + "\n")


if __name__ == "__main__":
    main()

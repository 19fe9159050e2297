"""led_depth throughput: training images/s through the real data pipeline (1920x1080 PNG + EXR
decoded, paper protocol crop/resize, DataLoader workers) against a bare torch loop of the same
model, loss and optimizer on tensors already in memory; evaluation images/s.

    .venv/bin/python benchmarks/bench_led_depth.py            # short run, writes benchmarks/results/led_depth.json

Goal: data loading costs under 10 % (pipeline images/s >= 0.9 x bare images/s). On a small shared
machine the two timings are noisy; the table also gives the time blocked waiting for a batch and
the CPU share of decoding, which do not depend on other load.
"""
from __future__ import annotations

import argparse
import json
import os
import platform
import sys
import tempfile
import time
from pathlib import Path

import torch
from torch.utils.data import DataLoader

from led_depth.data import DepthDataset, InMemory, index_frames, write_synthetic
from led_depth.evaluate import EvalOptions, evaluate
from led_depth.losses import DepthLoss
from led_depth.models import build_model, n_parameters
from led_depth.protocol import Protocol


def _step(model, opt, loss_fn, img, gt):
    loss = loss_fn(model(img), gt)["loss"]
    opt.zero_grad(set_to_none=True)
    loss.backward()
    opt.step()


def _proc_cpu_s(pid: int) -> float:
    """CPU seconds (user + system) of another process, from /proc (0 where unavailable)."""
    try:
        fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
        return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")
    except (OSError, IndexError, ValueError):
        return 0.0


def _median(xs):
    xs = sorted(xs)
    return xs[len(xs) // 2] if len(xs) % 2 else 0.5 * (xs[len(xs) // 2 - 1] + xs[len(xs) // 2])


def bench_train(name, size, batch, frames, rounds, per_round, warmup, workers, cache, sustained_steps=0):
    """Per-step times of the bare loop and the pipeline, in alternating blocks (both see the same
    background load of a shared machine); the best step of each counts."""
    torch.manual_seed(0)
    model = build_model(name).train()
    opt = torch.optim.AdamW(model.parameters(), lr=1e-3)
    loss_fn = DepthLoss()
    proto = Protocol(crop=640, size=size)
    ds = DepthDataset(frames, proto)
    if cache:
        ds = InMemory(ds)
    # bare loop: one batch already in memory, same model / loss / optimizer
    sample = [ds[i % len(ds)] for i in range(batch)]
    img = torch.stack([s["image"] for s in sample])
    gt = torch.stack([s["depth"] for s in sample])
    # pipeline: DataLoader over the files (or the cache), as led_depth.train runs it
    idx = [i % len(ds) for i in range((warmup + rounds * per_round) * batch)]
    loader = DataLoader(torch.utils.data.Subset(ds, idx), batch_size=batch, shuffle=False,
                        num_workers=0 if cache else workers)
    it = iter(loader)
    for _ in range(warmup):  # first steps allocate; the loader starts its workers
        _step(model, opt, loss_fn, img, gt)
        b = next(it)
        _step(model, opt, loss_fn, b["image"], b["depth"])
    bare_t, pipe_t, wait_t, bare_cpu = [], [], [], []
    for _ in range(rounds):
        for _ in range(per_round):
            t0, c0 = time.perf_counter(), time.process_time()
            _step(model, opt, loss_fn, img, gt)
            bare_t.append(time.perf_counter() - t0)
            bare_cpu.append(time.process_time() - c0)
        for _ in range(per_round):
            t0 = time.perf_counter()
            b = next(it)
            t1 = time.perf_counter()
            _step(model, opt, loss_fn, b["image"], b["depth"])
            pipe_t.append(time.perf_counter() - t0)
            wait_t.append(t1 - t0)
    # sustained: a fresh loader, consecutive steps only, so the workers get no time of their own
    sustained = cpu_overhead = main_cpu = worker_cpu = bare_cpu_step = None
    if sustained_steps:
        idx = [i % len(ds) for i in range((1 + sustained_steps) * batch)]
        it = iter(DataLoader(torch.utils.data.Subset(ds, idx), batch_size=batch, shuffle=False,
                             num_workers=0 if cache else workers))
        pids = [w.pid for w in getattr(it, "_workers", [])]
        w0 = sum(_proc_cpu_s(p) for p in pids)
        b = next(it)  # worker start-up
        _step(model, opt, loss_fn, b["image"], b["depth"])
        t0, c0 = time.perf_counter(), time.process_time()
        for b in it:
            _step(model, opt, loss_fn, b["image"], b["depth"])
            w1 = sum(_proc_cpu_s(p) for p in pids)  # before the workers exit
        sustained = sustained_steps * batch / (time.perf_counter() - t0)
        main_cpu = (time.process_time() - c0) / sustained_steps          # per step, main process
        worker_cpu = (w1 - w0) / (1 + sustained_steps)                   # per batch, all workers
        bare_mean = batch / (sum(bare_t) / len(bare_t))
        bare_cpu_step = _median(bare_cpu)
        cpu_overhead = 100.0 * ((main_cpu + worker_cpu) / bare_cpu_step - 1.0)
    # data loading alone (decode + protocol), one process
    raw = DepthDataset(frames, proto)
    k = min(len(frames), 4)
    t0 = time.perf_counter()
    for i in range(k):
        raw[i]
    load = k / (time.perf_counter() - t0)
    # best step (least disturbed by other load on a shared machine); medians kept in the JSON
    bare, pipe = batch / min(bare_t), batch / min(pipe_t)
    threads = torch.get_num_threads()
    decode_core_s = 0.0 if cache else 1.0 / load        # CPU seconds of one core per image
    compute_core_s = threads / bare                     # CPU seconds per image of the bare step
    return {"model": name, "parameters": n_parameters(model), "size": size, "batch": batch,
            "timed_steps": rounds * per_round,
            "data": "in-memory cache" if cache else f"files, {workers} workers",
            "bare_images_per_s": bare, "pipeline_images_per_s": pipe,
            "data_overhead_pct": 100.0 * (1.0 - pipe / bare),
            "bare_images_per_s_median": batch / _median(bare_t),
            "pipeline_images_per_s_median": batch / _median(pipe_t),
            "median_wait_for_batch_s": _median(wait_t), "decode_images_per_s_1proc": load,
            "data_cpu_share_pct": 100.0 * decode_core_s / (decode_core_s + compute_core_s),
            "sustained_pipeline_images_per_s": sustained,
            "cpu_s_per_step_bare": bare_cpu_step, "cpu_s_per_step_pipeline_main": main_cpu,
            "cpu_s_per_batch_workers": worker_cpu, "cpu_overhead_pct": cpu_overhead,
            "sustained_overhead_pct_vs_mean_bare": None if sustained is None else 100.0 * (1.0 - sustained / bare_mean),
            "bare_step_s": bare_t, "pipeline_step_s": pipe_t}


def bench_eval(name, size, batch, frames, workers):
    torch.manual_seed(0)
    model = build_model(name)
    ds = DepthDataset(frames, Protocol(crop=640, size=size))
    opts = EvalOptions(batch_size=batch, workers=workers, n_examples=0, progress=False, device="cpu")
    evaluate(model, torch.utils.data.Subset(ds, list(range(min(batch, len(ds))))), opts)  # warm-up
    t0 = time.perf_counter()
    res = evaluate(model, ds, opts)
    return {"model": name, "size": size, "batch": batch, "images": res["images"],
            "eval_images_per_s": res["images"] / (time.perf_counter() - t0)}


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--frames", type=int, default=8, help="synthetic 1920x1080 frames written")
    ap.add_argument("--rounds", type=int, default=3, help="alternating bare / pipeline blocks")
    ap.add_argument("--paper-steps", type=int, default=1, help="steps per block, paper U-Net")
    ap.add_argument("--cpu-steps", type=int, default=3, help="steps per block, CPU preset")
    ap.add_argument("--paper-sustained", type=int, default=2, help="consecutive pipeline steps, paper U-Net")
    ap.add_argument("--cpu-sustained", type=int, default=12, help="consecutive pipeline steps, CPU preset")
    ap.add_argument("--warmup", type=int, default=2)
    ap.add_argument("--threads", type=int, default=2)
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--paper-batch", type=int, default=2)
    ap.add_argument("--cpu-batch", type=int, default=8)
    ap.add_argument("--out", default=str(Path(__file__).parent / "results" / "led_depth.json"))
    args = ap.parse_args(argv)
    torch.set_num_threads(args.threads)
    load_before = os.getloadavg()
    with tempfile.TemporaryDirectory() as tmp:
        t0 = time.perf_counter()
        write_synthetic(tmp, illuminations=("Pattern",), splits=("test",), frames=args.frames,
                        size=(1080, 1920), uv=False)
        frames = index_frames(tmp, "Pattern", "test")
        print(f"wrote {len(frames)} synthetic 1920x1080 frames in {time.perf_counter() - t0:.1f} s", file=sys.stderr)
        train_rows = [
            bench_train("unet", 320, args.paper_batch, frames, args.rounds, args.paper_steps, args.warmup, args.workers, False,
                        args.paper_sustained),
            bench_train("unet_small", 160, args.cpu_batch, frames, args.rounds, args.cpu_steps, args.warmup, args.workers, False,
                        args.cpu_sustained),
            bench_train("unet_small", 160, args.cpu_batch, frames, args.rounds, args.cpu_steps, args.warmup, args.workers, True,
                        args.cpu_sustained),
        ]
        eval_rows = [bench_eval("unet", 320, args.paper_batch, frames, args.workers),
                     bench_eval("unet_small", 160, args.cpu_batch, frames, args.workers)]
    load_after = os.getloadavg()
    print(f"\ntraining (torch {torch.__version__}, {args.threads} threads, {os.cpu_count()} CPUs, "
          f"load average {load_before[0]:.1f} before, {load_after[0]:.1f} after)")
    print(f"{'model':<11} {'px':>4} {'batch':>5} {'data':<18} {'bare img/s':>10} {'pipeline img/s':>14} "
          f"{'overhead':>8} {'wait s':>7} {'sustained':>9} {'CPU ovh':>8} {'decode img/s':>12} {'data CPU':>8}")
    for r in train_rows:
        print(f"{r['model']:<11} {r['size']:>4} {r['batch']:>5} {r['data']:<18} {r['bare_images_per_s']:>10.2f} "
              f"{r['pipeline_images_per_s']:>14.2f} {r['data_overhead_pct']:>7.1f}% {r['median_wait_for_batch_s']:>7.3f} {r['sustained_pipeline_images_per_s'] or float('nan'):>9.2f} {r['cpu_overhead_pct'] if r['cpu_overhead_pct'] is not None else float('nan'):>7.1f}% {r['decode_images_per_s_1proc']:>12.1f} {r['data_cpu_share_pct']:>7.1f}%")
    print("img/s: best timed step; overhead = 1 - pipeline/bare; wait = median time blocked on the DataLoader;\n"
          "sustained = img/s of consecutive pipeline steps from a fresh loader (workers get no idle time);\n"
          "CPU ovh = CPU seconds per step of the pipeline (main + workers) / those of the bare step - 1\n"
          "  (OpenMP threads spinning on an oversubscribed machine inflate it: compare with the cache row);\n"
          "data CPU = decode+protocol CPU time / (that + the step's CPU time), the share of a fully loaded machine")
    print("\nevaluation (files, DataLoader workers, no_grad)")
    for r in eval_rows:
        print(f"{r['model']:<11} {r['size']:>4} {r['batch']:>5} {r['eval_images_per_s']:>8.2f} img/s")
    out = {"machine": {"cpus": os.cpu_count(), "threads": args.threads, "torch": torch.__version__,
                       "python": platform.python_version(), "processor": platform.processor() or platform.machine(),
                       "cuda": torch.cuda.is_available(),
                       "load_average_1min_before_after": [load_before[0], load_after[0]]},
           "args": vars(args), "train": train_rows, "eval": eval_rows,
           "time": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime())}
    Path(args.out).parent.mkdir(parents=True, exist_ok=True)
    Path(args.out).write_text(json.dumps(out, indent=2))
    print(f"\nwrote {args.out}")


if __name__ == "__main__":
    main()

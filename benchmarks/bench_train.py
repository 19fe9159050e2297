"""led_depth training speed by precision and memory layout: the trainer's own step
(led_depth.train.train_step) with the CPU preset's model, input and batch (unet_small, 160 px,
batch 8, DepthLoss, AdamW) as fp32, channels_last, bf16 autocast and both; torch.compile opt-in.

    .venv/bin/python benchmarks/bench_train.py                 # writes benchmarks/results/train_speed.json
    .venv/bin/python benchmarks/bench_train.py --compile       # + torch.compile variants (a minute each to compile)

The variants run interleaved, in round-robin blocks of steps, so that all see the same background
load of a shared machine; images/s is the batch over the median step time of each variant, the
ratio is to fp32 of the same run. Each variant then trains N steps from the same weights on the
same batches, and the loss trajectory is compared with fp32's; an fp32 run from another seed's
weights gives the scale of seed noise for that comparison.
"""
from __future__ import annotations

import os

# Inductor's default pool of compile workers made every variant of a run several times slower on a
# small machine (issue 23); one compile thread did not. Set before torch reads its configuration.
os.environ.setdefault("TORCHINDUCTOR_COMPILE_THREADS", "1")

import argparse  # noqa: E402
import copy  # noqa: E402
import json  # noqa: E402
import platform  # noqa: E402
import statistics  # noqa: E402
import sys  # noqa: E402
import tempfile  # noqa: E402
import time  # noqa: E402
from pathlib import Path  # noqa: E402

import torch  # noqa: E402

from led_depth.data import DepthDataset, index_frames, write_synthetic  # noqa: E402
from led_depth.losses import DepthLoss  # noqa: E402
from led_depth.models import build_model, n_parameters  # noqa: E402
from led_depth.protocol import Protocol  # noqa: E402
from led_depth.train import cpu_flags, native_bf16, train_step  # noqa: E402

# name: (channels_last, precision, torch.compile)
VARIANTS = {"fp32": (False, "fp32", False), "channels_last": (True, "fp32", False),
            "bf16": (False, "bf16", False), "channels_last+bf16": (True, "bf16", False)}
COMPILED = {"compile+channels_last": (True, "fp32", True), "compile+channels_last+bf16": (True, "bf16", True)}


def _batches(root: str, size: int, batch: int, count: int) -> list[tuple[torch.Tensor, torch.Tensor]]:
    """`count` batches of the synthetic dataset (written at `size`, so the protocol only caps depth)."""
    ds = DepthDataset(index_frames(root, "Pattern", "train"), Protocol(crop=None, size=size))
    out = []
    for b in range(count):
        items = [ds[(b * batch + i) % len(ds)] for i in range(batch)]
        out.append((torch.stack([s["image"] for s in items]), torch.stack([s["depth"] for s in items])))
    return out


class Variant:
    """A model, its AdamW and the step settings of one variant, from given initial weights."""

    def __init__(self, name, spec, init_model, lr):
        self.name, (self.channels_last, self.precision, self.compiled) = name, spec
        self.model = copy.deepcopy(init_model).train()
        if self.channels_last:
            self.model = self.model.to(memory_format=torch.channels_last)
        self.opt = torch.optim.AdamW(self.model.parameters(), lr=lr)
        self.forward = torch.compile(self.model) if self.compiled else self.model
        self.loss = DepthLoss()

    def step(self, img, gt) -> float:
        terms = train_step(self.forward, self.opt, self.loss, img, gt, None, self.precision, self.channels_last)
        return float(terms["loss"].detach())


def time_variants(specs, init_model, batch, rounds, steps, warmup, lr) -> dict:
    """Per-step seconds of each variant, in round-robin blocks; the first (warm-up / compile) steps apart."""
    img, gt = batch
    variants = [Variant(n, s, init_model, lr) for n, s in specs.items()]
    first_s = {}
    for v in variants:
        t0 = time.perf_counter()
        for _ in range(warmup):
            v.step(img, gt)
        first_s[v.name] = time.perf_counter() - t0
    step_s = {v.name: [] for v in variants}
    for _ in range(rounds):
        for v in variants:
            for _ in range(steps):
                t0 = time.perf_counter()
                v.step(img, gt)
                step_s[v.name].append(time.perf_counter() - t0)
    return {"step_s": step_s, "warmup_s": first_s}


def trajectories(specs, init_model, batches, n_steps, lr, seed_model) -> dict:
    """Loss of each of `n_steps` steps per variant from the same weights and batches; 'fp32 seed 1'
    starts from other weights (the seed-noise reference)."""
    runs = {name: (spec, init_model) for name, spec in specs.items()}
    runs["fp32 seed 1"] = (VARIANTS["fp32"], seed_model)
    out = {}
    for name, (spec, model) in runs.items():
        v = Variant(name, spec, model, lr)
        out[name] = [v.step(*batches[i % len(batches)]) for i in range(n_steps)]
    return out


def max_rel_diff(a, b) -> float:
    return max(abs(x - y) / abs(y) for x, y in zip(a, b))


def summarise(timing, losses, batch) -> list[dict]:
    ref = losses["fp32"]
    fp32_ips = batch / statistics.median(timing["step_s"]["fp32"])
    rows = []
    for name, times in timing["step_s"].items():
        ips = batch / statistics.median(times)
        rows.append({"variant": name, "images_per_s": ips, "ratio_to_fp32": ips / fp32_ips,
                     "images_per_s_best": batch / min(times), "warmup_s": timing["warmup_s"][name],
                     "loss_max_rel_diff_to_fp32": max_rel_diff(losses[name], ref) if name in losses else None,
                     "final_loss": losses[name][-1] if name in losses else None})
    return rows


def print_table(args, rows, seed_noise, load_before, load_after, wall):
    print(f"{args.model} {args.size} px batch {args.batch}, torch {torch.__version__}, {args.threads} threads, "
          f"CPU capability {torch.backends.cpu.get_cpu_capability()}, native bf16: {native_bf16(torch.device('cpu'))}; "
          f"load average {load_before[0]:.1f} before, {load_after[0]:.1f} after; {wall:.0f} s")
    print(f"{'variant':<28} {'img/s':>7} {'x fp32':>7} {'best img/s':>10} {'warm-up s':>9} {'loss diff':>10}")
    for r in rows:
        diff = r["loss_max_rel_diff_to_fp32"]
        print(f"{r['variant']:<28} {r['images_per_s']:>7.2f} {r['ratio_to_fp32']:>7.2f} {r['images_per_s_best']:>10.2f} "
              f"{r['warmup_s']:>9.1f} {diff if diff is not None else float('nan'):>10.2e}")
    print(f"loss diff: max relative difference of the {args.trajectory_steps}-step loss trajectory to fp32; "
          f"fp32 from another seed's weights: {seed_noise:.2e}")


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--rounds", type=int, default=4, help="round-robin blocks of every variant")
    ap.add_argument("--steps", type=int, default=3, help="steps per variant in one block")
    ap.add_argument("--warmup", type=int, default=2, help="untimed first steps per variant (compile included)")
    ap.add_argument("--trajectory-steps", type=int, default=50, help="steps of the loss comparison")
    ap.add_argument("--trajectory-size", type=int, default=None, help="input px of the loss comparison (default: --size)")
    ap.add_argument("--trajectory-batch", type=int, default=None, help="batch of the loss comparison (default: --batch)")
    ap.add_argument("--compile", action="store_true", help="add torch.compile variants (TORCHINDUCTOR_COMPILE_THREADS=1)")
    ap.add_argument("--model", default="unet_small")
    ap.add_argument("--size", type=int, default=160)
    ap.add_argument("--batch", type=int, default=8)
    ap.add_argument("--lr", type=float, default=1e-3)
    ap.add_argument("--threads", type=int, default=2)
    ap.add_argument("--out", default=str(Path(__file__).parent / "results" / "train_speed.json"))
    args = ap.parse_args(argv)
    torch.set_num_threads(args.threads)
    specs = {**VARIANTS, **(COMPILED if args.compile else {})}
    load_before = os.getloadavg()
    with tempfile.TemporaryDirectory() as tmp:
        write_synthetic(tmp, illuminations=("Pattern",), splits=("train",), frames=args.batch,
                        size=(args.size, args.size), uv=False)
        timed_batch = _batches(tmp, args.size, args.batch, 1)[0]
    with tempfile.TemporaryDirectory() as tmp:
        t_size, t_batch = args.trajectory_size or args.size, args.trajectory_batch or args.batch
        write_synthetic(tmp, illuminations=("Pattern",), splits=("train",), frames=4 * t_batch,
                        size=(t_size, t_size), uv=False)
        batches = _batches(tmp, t_size, t_batch, 4)
    torch.manual_seed(0)
    init_model = build_model(args.model)
    torch.manual_seed(1)
    seed_model = build_model(args.model)
    t0 = time.perf_counter()
    timing = time_variants(specs, init_model, timed_batch, args.rounds, args.steps, args.warmup, args.lr)
    losses = trajectories(specs, init_model, batches, args.trajectory_steps, args.lr, seed_model)
    wall = time.perf_counter() - t0
    load_after = os.getloadavg()
    rows = summarise(timing, losses, args.batch)
    seed_noise = max_rel_diff(losses["fp32 seed 1"], losses["fp32"])
    print_table(args, rows, seed_noise, load_before, load_after, wall)
    flags = cpu_flags()
    out = {"machine": {"cpus": os.cpu_count(), "threads": args.threads, "torch": torch.__version__,
                       "python": platform.python_version(), "processor": platform.processor() or platform.machine(),
                       "cpu_capability": torch.backends.cpu.get_cpu_capability(),
                       "bf16_flags": sorted(f for f in flags if "bf16" in f or f.startswith("amx")),
                       "native_bf16": native_bf16(torch.device("cpu")), "cuda": torch.cuda.is_available(),
                       "load_average_1min_before_after": [load_before[0], load_after[0]]},
           "args": vars(args), "parameters": n_parameters(init_model), "wall_s": wall, "rows": rows,
           "seed_noise_max_rel_diff": seed_noise, "losses": losses, "step_s": timing["step_s"],
           "time": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime())}
    Path(args.out).parent.mkdir(parents=True, exist_ok=True)
    Path(args.out).write_text(json.dumps(out, indent=2))
    print(f"wrote {args.out}", file=sys.stderr)


if __name__ == "__main__":
    main()

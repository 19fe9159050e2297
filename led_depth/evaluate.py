"""Evaluation on a test split: the nine metrics in ROI, O-ROI and full image (pooled over every
pixel of the test set, or the official per-batch mean), metrics per 10 m GT-distance bin, and a
qualitative figure."""
from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path

import torch
from torch.utils.data import DataLoader, Dataset

from ledsim.io import atomic_write_text

from . import plots, tables
from .data import DepthDataset, index_frames
from .errors import LedDepthError
from .inputs import input_loader
from .masks import LIT_MASKS, MASKS, ROAD_USER_MASKS, region_mask, roi_box
from .metrics import MetricAccumulator
from .protocol import Protocol
from .train import model_from_checkpoint, predict, resolve_device

REGION_LABEL = {"roi": "ROI", "oroi": "O-ROI", "full": "Full", "lit": "Lit", "roi_lit": "ROI lit",
                "roi_unlit": "ROI unlit", "road_users": "Road users", "roi_road_users": "ROI road users"}


@dataclass
class EvalOptions:
    masks: tuple = ("roi", "oroi", "full")
    reduction: str = "pooled"           # or "batch": the official script's per-batch mean
    bin_edges: tuple = tuple(range(0, 101, 10))
    bin_mask: str = "full"              # region of the distance curve
    batch_size: int = 8
    workers: int = 2
    device: str = "auto"
    roi_box: tuple | None = None
    sky_mask: bool = False
    n_examples: int = 3
    progress: bool = True
    extra: dict = field(default_factory=dict)

    def check(self):
        for m in (*self.masks, self.bin_mask):
            if m not in MASKS:
                raise LedDepthError(f"unknown mask {m!r}; choose from {', '.join(MASKS)}")
        if self.reduction not in ("pooled", "batch"):
            raise LedDepthError(f"reduction must be 'pooled' or 'batch', not {self.reduction!r}")


@torch.no_grad()
def evaluate(model: torch.nn.Module, dataset: Dataset, opts: EvalOptions | None = None,
             max_depth: float = 100.0) -> dict:
    """-> {'metrics': {mask: dict}, 'bins': [rows], 'examples': [...], 'images': int}."""
    opts = opts or EvalOptions()
    opts.check()
    device = resolve_device(opts.device)
    model = model.to(device).eval()
    accs = {m: MetricAccumulator(opts.reduction) for m in opts.masks}
    bins = MetricAccumulator("pooled", opts.bin_edges)
    loader = DataLoader(dataset, batch_size=opts.batch_size, shuffle=False, num_workers=opts.workers)
    from tqdm.auto import tqdm
    examples, n = [], 0
    for batch in tqdm(loader, desc="eval", leave=False, disable=not opts.progress):
        pred = predict(model, batch["image"].to(device), max_depth).cpu()
        gt, valid, lit = batch["depth"], batch["valid"], batch.get("lit")
        def mask(kind):
            m = region_mask(kind, gt.shape, lit=lit, road_users=batch.get("road_users"), box=opts.roi_box)
            return m & valid if opts.sky_mask else m
        for kind, acc in accs.items():
            acc.update(pred, gt, mask(kind))
        bins.update(pred, gt, mask(opts.bin_mask))
        for i in range(min(opts.n_examples - len(examples), len(pred))):
            examples.append({"image": batch["image"][i], "gt": gt[i], "pred": pred[i], "index": int(batch["index"][i])})
        n += len(pred)
    return {"metrics": {k: a.compute() for k, a in accs.items()}, "bins": bins.compute_bins(),
            "examples": examples, "images": n}


def evaluate_checkpoint(checkpoint, root, illumination: str, split: str = "test", *, out=None,
                        opts: EvalOptions | None = None, protocol: Protocol | None = None,
                        label: str | None = None) -> dict:
    """Evaluate a checkpoint on ``ROOT/<illumination>/<split>``; write tables and figures to ``out``."""
    opts = opts or EvalOptions()
    opts.check()
    model, cfg = model_from_checkpoint(checkpoint)
    protocol = protocol or Protocol(crop=cfg.crop, size=cfg.size, max_depth=cfg.max_depth,
                                    depth_resize=cfg.depth_resize, sky_mask=opts.sky_mask)
    lit = any(m in LIT_MASKS for m in (*opts.masks, opts.bin_mask))
    users = any(m in ROAD_USER_MASKS for m in (*opts.masks, opts.bin_mask))
    frames = index_frames(root, illumination, split, require_uv=lit, require_semantic=users)
    dataset = DepthDataset(frames, protocol, with_lit=lit, with_road_users=users,
                           inputs=input_loader(cfg.input))   # the input the model was trained on
    res = evaluate(model, dataset, opts, protocol.max_depth)
    res["checkpoint"], res["illumination"], res["split"] = str(checkpoint), illumination, split
    if out is not None:
        write_report(res, out, label or f"{cfg.train_illumination}→{illumination}", opts)
    return res


def write_report(res: dict, out, label: str, opts: EvalOptions) -> None:
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    rows = [(f"({label}) {REGION_LABEL[k]}", m) for k, m in res["metrics"].items()]
    note = f"Metrics {'pooled over all test pixels' if opts.reduction == 'pooled' else 'averaged over batches (official)'}; {res['images']} images."
    tables.write_csv(out / "metrics.csv", rows, extra=("n",))
    tables.write_markdown(out / "metrics.md", rows, note=note, bold=False)   # regions of one model do not compete
    tables.write_csv(out / "distance.csv", [(f"{r['lo']:g}-{r['hi']:g}", r) for r in res["bins"]],
                     label="distance_m", extra=("n",))
    plots.rmse_over_distance({label: res["bins"]}, out / "rmse_over_distance.png")
    if res["examples"]:
        h, w = res["examples"][0]["gt"].shape[-2:]
        plots.qualitative(res["examples"], out / "qualitative.png", roi_box=roi_box(h, w, opts.roi_box))
    slim = {k: v for k, v in res.items() if k != "examples"}
    atomic_write_text(out / "metrics.json", json.dumps(slim, indent=2))

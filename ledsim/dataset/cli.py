"""`ledsim dataset generate|verify|stats|preview|export`."""
from __future__ import annotations

import argparse
import dataclasses
import json
import sys
from pathlib import Path

from ..cli_base import add_quiet
from ..errors import LedsimError
from ..signals import sigterm_as_interrupt
from .config import load_config
from .export import export_webdataset
from .generate import generate
from .labels_export import export_labels
from .stats import contact_sheet, dataset_stats, format_stats
from .verify import verify

EPILOG = """\
examples:
  ledsim dataset generate configs/default.toml --out out/ds            # one worker per core
  ledsim dataset generate configs/nsdd.toml --out /data/nsdd --workers 8
  ledsim dataset generate configs/nsdd.toml --out /shared/nsdd --executor ray --address auto
  ledsim dataset verify out/ds
  ledsim dataset stats out/ds
  ledsim dataset preview out/ds --out sheet.png
  ledsim dataset export out/ds --format webdataset --out out/ds_wds
  ledsim dataset export out/ds --format coco --out out/ds_coco       # instances_<split>.json
  ledsim dataset export out/ds --format kitti --out out/ds_kitti     # <split>/label_2, calib, image_2

layout: ROOT/<illumination>/<split>/<map>/<modality>/<frame>.<ext> (NSDD), plus ROOT/dataset.json and
ROOT/manifest.jsonl. Interrupted runs (Ctrl-C, kill -9, power loss) resume with the same command.
"""


def register(sub) -> None:
    p = sub.add_parser("dataset", help="batch synthesis of pattern / high-beam pairs in the NSDD layout",
                       description="Generate, check, summarise and export datasets in the NSDD layout.",
                       epilog=EPILOG, formatter_class=argparse.RawDescriptionHelpFormatter)
    dsub = p.add_subparsers(dest="dataset_command", metavar="ACTION", parser_class=type(p))
    p.set_defaults(func=lambda args: (p.print_help(), 2)[1])

    g = dsub.add_parser("generate", help="render a dataset from a TOML config (resumable)",
                        description="Render every frame of CONFIG into ROOT; rerun to resume.")
    g.add_argument("config", help="dataset config (TOML); see configs/default.toml")
    g.add_argument("--out", "-o", required=True, metavar="ROOT", help="dataset folder")
    g.add_argument("--workers", "-j", type=int, default=None, help="parallel workers (default: one per core)")
    g.add_argument("--threads", type=int, default=None, help="render threads per worker (default: cores / workers)")
    g.add_argument("--executor", choices=("local", "ray"), default="local", help="local processes or a Ray cluster")
    g.add_argument("--address", default=None, help="Ray cluster address (default: a private local instance)")
    g.add_argument("--frames", type=int, default=None, help="override frames_per_map")
    g.add_argument("--width", type=int, default=None, help="override the image width")
    g.add_argument("--height", type=int, default=None, help="override the image height")
    g.add_argument("--spp", type=int, default=None, help="override samples per pixel")
    g.add_argument("--variant", default=None, help="Mitsuba variant (default: automatic)")
    g.add_argument("--cull", action="store_true", default=None,
                   help="cull procedural geometry outside the view and every lamp's shadow reach (key 'cull')")
    add_quiet(g, "no progress bar")
    g.set_defaults(func=run_generate)

    v = dsub.add_parser("verify", help="check a dataset: complete frames, checksums, aligned pairs, no orphans")
    v.add_argument("root")
    v.add_argument("--no-checksums", action="store_true", help="check sizes only (fast)")
    v.set_defaults(func=run_verify)

    s = dsub.add_parser("stats", help="frame counts, class and depth histograms, luminance")
    s.add_argument("root")
    s.add_argument("--max-frames", type=int, default=200, help="frames sampled for the histograms (default 200)")
    s.add_argument("--json", action="store_true", help="print JSON")
    s.set_defaults(func=run_stats)

    pv = dsub.add_parser("preview", help="a contact sheet PNG")
    pv.add_argument("root", help="dataset folder (ROOT of 'ledsim dataset generate')")
    pv.add_argument("--out", "-o", default=None, help="PNG to write (default: ROOT.preview.png beside ROOT)")
    pv.add_argument("--frames", type=int, default=8, help="frames on the sheet (default 8)")
    pv.set_defaults(func=run_preview)

    e = dsub.add_parser("export", help="export to tar shards (WebDataset), or the boxes as COCO / KITTI",
                        description="webdataset: tar shards of every file; coco: OUT/instances_<split>.json, "
                                    "file_name relative to ROOT; kitti: OUT/<split>/{label_2,calib,image_2} "
                                    "(docs/dataset.md, Export)")
    e.add_argument("root", help="dataset folder (ROOT of 'ledsim dataset generate')")
    e.add_argument("--format", choices=("webdataset", "coco", "kitti"), default="webdataset",
                   help="webdataset: tar shards of whole frames (default); coco / kitti: the boxes")
    e.add_argument("--out", "-o", default=None, help="output folder (default: ROOT.<format> beside ROOT)")
    e.add_argument("--illumination", default=None, metavar="FOLDER",
                   help="coco / kitti: the illumination folder whose ldr_color images the labels point at "
                        "(ROOT/FOLDER; default: the first)")
    e.add_argument("--shard-size", type=int, default=1000, help="frames per shard (default 1000)")
    e.set_defaults(func=run_export)


def _log(msg):
    print(msg, file=sys.stderr)


def run_generate(args) -> int:
    for value, what in ((args.workers, "--workers"), (args.threads, "--threads"), (args.width, "--width"),
                        (args.height, "--height"), (args.spp, "--spp")):
        if value is not None and value < 1:
            raise LedsimError(f"{what} must be at least 1, got {value}")
    if args.frames is not None and args.frames < 0:
        raise LedsimError(f"--frames must be >= 0, got {args.frames}")
    cfg = load_config(args.config, overrides={"frames_per_map": args.frames, "width": args.width,
                                              "height": args.height, "spp": args.spp, "variant": args.variant,
                                              "cull": args.cull})
    if args.frames is not None:
        cfg = dataclasses.replace(cfg, maps=tuple(dataclasses.replace(m, frames=args.frames) for m in cfg.maps))
    with sigterm_as_interrupt():   # kill / a scheduler's stop: the same clean stop as Ctrl-C
        summary = generate(cfg, args.out, workers=args.workers, threads=args.threads, executor=args.executor,
                           address=args.address, progress=not args.quiet, log=_log)
    _log(summary.text())
    if summary.interrupted:
        return 130
    return 0 if summary.complete else 1


def run_verify(args) -> int:
    problems, n = verify(args.root, checksums=not args.no_checksums)
    if problems:
        for p in problems:
            print(p)
        print(f"ledsim dataset verify: {len(problems)} problem(s) in {args.root}", file=sys.stderr)
        return 1
    print(f"ledsim dataset verify: OK, {n} frames, every file accounted for")
    return 0


def run_stats(args) -> int:
    st = dataset_stats(args.root, max_frames=args.max_frames)
    print(json.dumps(st, indent=2, sort_keys=True) if args.json else format_stats(st))
    return 0


def run_preview(args) -> int:
    out = args.out or str(Path(args.root).absolute().parent / (Path(args.root).absolute().name + ".preview.png"))
    contact_sheet(args.root, out, frames=args.frames)
    _log(f"ledsim dataset preview: -> {out}")
    return 0


def run_export(args) -> int:
    if args.shard_size < 1:
        raise LedsimError(f"--shard-size must be at least 1, got {args.shard_size}")
    if args.illumination is not None and args.format == "webdataset":
        raise LedsimError("--illumination is for --format coco or kitti (webdataset exports every folder)")
    out = args.out or str(Path(args.root).absolute().parent / (Path(args.root).absolute().name + "." + args.format))
    if args.format == "webdataset":
        shards = export_webdataset(args.root, out, shard_size=args.shard_size)
        _log(f"ledsim dataset export: {len(shards)} shard(s) -> {out}")
        return 0
    result = export_labels(args.format, args.root, out, illumination=args.illumination)
    what = f"{len(result)} split file(s)" if args.format == "coco" else f"{result} frame(s)"
    _log(f"ledsim dataset export: {args.format}, {what} -> {out}")
    return 0

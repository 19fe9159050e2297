"""led-depth: train, eval, sweep and reproduce depth networks on ledsim / NSDD data, learn-pattern the HD pattern with one; defaults are the paper's protocol.

User mistakes (missing root, mismatched dataset, bad option) print one line and exit 2.
"""
from __future__ import annotations

import argparse
import sys

from ledsim.cli_base import DefaultsHelpFormatter, Parser, add_quiet, run_main

from . import __version__

EPILOG = """\
paper protocol: centre crop 640 -> resize 320 (image and depth), depth > 100 m (sky) = 100 m,
U-Net 64-1024 (31 M), AdamW lr 1e-3, batch 32, 70 epochs, best epoch by validation RMSE,
loss = log L1 + L1(Sobel gradients) + normal cosine; metrics in ROI mask[165:210, 20:270].

examples:
  led-depth train NSDD --illumination Pattern --out runs/led
  led-depth train NSDD --preset cpu --illumination HB --out runs/hb_cpu
  led-depth eval runs/led/best.pt NSDD --illumination Pattern --out runs/led/eval
  led-depth sweep domain NSDD --preset cpu --out runs/sweeps
  torchrun --nproc_per_node 4 -m led_depth.cli train NSDD --out runs/led_ddp
"""


REPRODUCE_EPILOG = """\
configs shipped:
  configs/reproduce_cpu.toml    scaled protocol for a 2-core CPU (about 2 h all in)
  configs/reproduce_paper.toml  the paper's protocol (320 px, checker0.5, U-Net, 70 epochs; a GPU)
output: OUT/data (the dataset), OUT/runs/<run> (checkpoints, logs, evaluations), OUT/report
"""


LEARN_DESCRIPTION = """\
Train a depth network and the HD pattern P together on a ledsim dataset's frames:
input = camera(scene lights S + the module's image under P), P in [0, 1] per pixel (each pixel at
most the module's own photometry), its mean held at the checker's energy, the pixels whose light
reaches zone III or B50L held off. Writes OUT/pattern.exr (ledsim render -p image:OUT/pattern.exr),
OUT/pattern.png and OUT/result.json (energy, zone III, B50L, cost). The frames' relight captures
are made once into OUT/captures; OUT/last.pt after every epoch: run the same command again after an
interruption and it resumes. docs/learned_patterns.md.
"""
LEARN_EPILOG = """
example:
  led-depth learn-pattern configs/learn_pattern_cpu.toml --out out/learned
  ledsim render scenes/demo_street.xml -p image:out/learned/pattern.exr --out out/learned_render
"""


def _size(text: str):
    t = text.strip().lower()
    if t in ("none", "no", "0", "off"):
        return None
    try:
        if "x" in t:
            h, w = (int(v) for v in t.split("x"))
            return (h, w)
        return int(t)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected N, HxW or 'none', not {text!r}") from None


def _fraction(text: str) -> float:
    try:
        v = float(text.rstrip("%")) / (100.0 if text.endswith("%") else 1.0)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a number like 0.1 or 10%, not {text!r}") from None
    return v


def _list(text: str) -> list[str]:
    items = [t.strip() for t in text.split(",") if t.strip()]
    if not items:   # a sweep over no domains, an evaluation of no region: nothing to run
        raise argparse.ArgumentTypeError(f"expected one or more names separated by ',', not {text!r}")
    return items


def _model_arg(text: str):
    k, sep, v = text.partition("=")
    if not sep:
        raise argparse.ArgumentTypeError(f"expected KEY=VALUE, not {text!r}")
    try:
        v = int(v)
    except ValueError:
        try:
            v = float(v)
        except ValueError:
            pass
    return k.strip(), v


def _train_options(p, show: bool):
    from .models import available
    from .models.position import EXTRA_CHANNELS
    from .train import PRESETS, TrainConfig
    c = TrainConfig()
    S = argparse.SUPPRESS

    def d(v):
        return v if show else S
    g = p.add_argument_group("training (defaults: the paper's; a --preset changes those you do not give)")
    g.add_argument("--preset", choices=list(PRESETS), default=d("paper"),
                   help="paper | cpu (unet_small, 160 px, batch 8, 10 epochs) | tiny (smoke tests)")
    g.add_argument("--out", default=d(c.out), metavar="DIR", help="run folder: last.pt, best.pt, log.csv, config.json")
    g.add_argument("--illumination", dest="train_illumination", default=d(c.train_illumination), metavar="FOLDER",
                   help="illumination folder of the dataset to train on (ROOT/FOLDER: HB, Pattern, ...; not a "
                        "spec, that is 'ledsim render --illumination'), or several joined by ',' evenly "
                        "mixed (each scene once, e.g. C050,C025,C0125 of configs/pattern_study.toml)")
    g.add_argument("--val-illumination", default=d(None), metavar="FOLDER",
                   help="illumination folder to validate on (None: the training one)")
    g.add_argument("--hb-share", type=_fraction, default=d(None), metavar="S",
                   help="mixed-domain training: share of HB scenes (rest from Pattern), e.g. 0.1")
    g.add_argument("--fraction", type=_fraction, default=d(c.fraction), metavar="F", help="share of the training set used (0-1 or N%%)")
    g.add_argument("--train-split", default=d(c.train_split), metavar="SPLIT", help="training split folder")
    g.add_argument("--val-split", default=d(c.val_split), metavar="SPLIT", help="validation split folder")
    g.add_argument("--model", default=d(c.model), metavar="NAME", help="one of: " + "; ".join(f"{k} ({v})" for k, v in available().items()))
    g.add_argument("--model-arg", dest="model_kwargs", type=_model_arg, action="append", default=d([]), metavar="KEY=VALUE",
                   help="KEY=VALUE passed to the model builder, e.g. encoder=resnet18 (repeatable)")
    g.add_argument("--extra-channel", dest="extra_channels", choices=list(EXTRA_CHANNELS), action="append", default=d([]),
                   help="append to the image what a translation-equivariant CNN cannot know by itself, where a "
                        "pattern cell should fall: xy = each pixel's coordinates; reference = the pattern on a wall "
                        "at 20 m seen by the dataset's camera (led_depth/reference.py); repeatable")
    g.add_argument("--epochs", type=int, default=d(c.epochs), metavar="N", help="training epochs")
    g.add_argument("--batch-size", type=int, default=d(c.batch_size), metavar="N", help="global batch (split over torchrun processes)")
    g.add_argument("--lr", type=float, default=d(c.lr), help="AdamW learning rate")
    g.add_argument("--weight-decay", type=float, default=d(c.weight_decay), metavar="W", help="AdamW weight decay")
    g.add_argument("--loss", default=d("depth=log_l1,grad=l1,normal=1"), metavar="SPEC",
                   help="loss terms for the ablation: depth=log_l1|l1|none, grad=l1|log_l1|none, normal=1|0, w_grad, w_normal")
    g.add_argument("--train-mask", default=d(c.train_mask), help="pixels the loss sees: full | roi (ROI-only training) | lit")
    g.add_argument("--val-mask", default=d(c.val_mask), help="region whose validation RMSE picks the best epoch")
    g.add_argument("--curve-mask", dest="curve_masks", action="append", default=d([]), metavar="REGION",
                   help="also log this region's validation RMSE every epoch (log.csv val_<REGION>_rmse: learning "
                        "curves; repeatable)")
    g.add_argument("--snapshot-epoch", dest="snapshot_epochs", type=int, action="append", default=d([]), metavar="N",
                   help="after epoch N keep the best checkpoint so far as OUT/best_e<NNN>.pt: the same run cut "
                        "short at N epochs (repeatable)")
    g.add_argument("--workers", type=int, default=d(c.workers), metavar="N", help="DataLoader worker processes")
    g.add_argument("--seed", type=int, default=d(c.seed), help="seed of init, shuffling and subsets")
    g.add_argument("--resume", action="store_true", default=d(False), help="continue from OUT/last.pt if present")
    g.add_argument("--tensorboard", action="store_true", default=d(False), help="also log to OUT/tensorboard (needs tensorboard)")
    g.add_argument("--cache", action="store_true", default=d(False), help="keep decoded frames in memory")
    g.add_argument("--max-steps", type=int, default=d(None), metavar="N", help="cap on batches per epoch (smoke runs)")
    g.add_argument("--precision", choices=["auto", "fp32", "bf16"], default=d(c.precision),
                   help="training step: fp32, bf16 autocast (weights, loss, validation stay fp32), or auto: bf16 "
                        "on a GPU or CPU with native bf16 (AVX512-BF16 / AMX), fp32 elsewhere")
    g.add_argument("--channels-last", action=argparse.BooleanOptionalAction, default=d(c.channels_last),
                   help="NHWC memory layout for model and batches")


def _protocol_options(p, show: bool, train: bool = True):
    from .train import TrainConfig
    c = TrainConfig()
    S = argparse.SUPPRESS

    def d(v):
        return v if show else S
    g = p.add_argument_group("protocol" + ("" if train else " (default: the checkpoint's)"))
    g.add_argument("--crop", type=_size, default=d(c.crop if train else None), metavar="N|HxW|none", help="centre crop: N, HxW or none")
    g.add_argument("--size", type=_size, default=d(c.size if train else None), metavar="N|HxW|none", help="resize after the crop: N, HxW or none")
    g.add_argument("--max-depth", type=float, default=d(c.max_depth if train else None), metavar="M", help="depth cap in m (sky = cap)")
    g.add_argument("--depth-resize", choices=["bilinear", "nearest", "min"], default=d(c.depth_resize if train else None),
                   help="how GT depth is resized (the paper: bilinear, which blends edges)")
    g.add_argument("--sky-mask", action="store_true", default=d(False), help="leave sky / inf depth out of loss and metrics")
    g.add_argument("--roi", default=d(None), metavar="Y0,Y1,X0,X1", help="ROI box in output pixels (None: the paper's, scaled to the output size)")
    g.add_argument("--device", default=d("auto"), metavar="DEV", help="auto | cpu | cuda | cuda:N")


def _eval_options(p):
    g = p.add_argument_group("evaluation")
    g.add_argument("--masks", type=_list, default="roi,oroi,full", metavar="LIST", help="regions: roi, oroi, full, lit (pixels the HD module lights), roi_lit, roi_unlit (the ROI split by the module's light), road_users, roi_road_users (other road users' pixels, from semantic_segmentation)")
    g.add_argument("--reduction", choices=["pooled", "batch"], default="pooled",
                   help="pooled over all test pixels, or the official mean of per-batch values")
    g.add_argument("--bin-size", type=float, default=10.0, metavar="M", help="width of the distance bins in m")
    g.add_argument("--bin-mask", default="full", metavar="MASK", help="region of the over-distance curve")
    g.add_argument("--eval-batch-size", type=int, default=8, metavar="N", help="evaluation batch size")
    g.add_argument("--eval-workers", type=int, default=2, metavar="N", help="evaluation DataLoader workers")
    g.add_argument("--examples", type=int, default=3, metavar="N", help="frames in the qualitative figure")
    g.add_argument("--test-split", default="test", metavar="SPLIT", help="test split folder")


def build_parser(show_defaults: bool = True) -> argparse.ArgumentParser:
    parser = Parser(prog="led-depth", description=__doc__.splitlines()[0], epilog=EPILOG, formatter_class=DefaultsHelpFormatter)
    parser.add_argument("--version", action="version", version=f"led-depth {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", parser_class=Parser)

    t = sub.add_parser("train", help="train a depth network", formatter_class=DefaultsHelpFormatter, epilog=EPILOG,
                       description="Train on ROOT/<illumination>/train, validate on ROOT/<illumination>/val.")
    t.add_argument("root", help="dataset root in the ledsim / NSDD layout")
    _train_options(t, show_defaults)
    _protocol_options(t, show_defaults)
    add_quiet(t, "no progress bars")
    t.set_defaults(func=cmd_train)

    e = sub.add_parser("eval", help="evaluate a checkpoint (ROI, O-ROI, full; per distance)", formatter_class=DefaultsHelpFormatter,
                       description="Nine metrics as the paper's tables, distance curve, qualitative figure.")
    e.add_argument("checkpoint", help="best.pt / last.pt written by led-depth train")
    e.add_argument("root", help="dataset root in the ledsim / NSDD layout")
    e.add_argument("--illumination", default=None, metavar="FOLDER",
                   help="illumination folder to test on (ROOT/FOLDER; None: the training one)")
    e.add_argument("--out", default=None, metavar="DIR", help="folder for metrics.csv/.md/.json, distance.csv, figures (None: print only)")
    _eval_options(e)
    _protocol_options(e, True, train=False)
    add_quiet(e, "no progress bars")
    e.set_defaults(func=cmd_eval)

    s = sub.add_parser("sweep", help="cross-domain matrix, data efficiency, HB share, loss ablation",
                       formatter_class=DefaultsHelpFormatter, description="Train and evaluate a family of runs (resumable).")
    s.add_argument("kind", choices=["domain", "fraction", "mix", "loss"])
    s.add_argument("root", help="dataset root in the ledsim / NSDD layout")
    s.add_argument("--illuminations", type=_list, default="HB,Pattern", metavar="FOLDER,FOLDER",
                   help="illumination folders, the domains (mix: HB first)")
    s.add_argument("--values", type=_list, default=None,
                   help="fractions (fraction: 0.1,0.2,0.5,1), HB shares (mix: 0,0.1,0.25,0.5,1) or loss variants")
    s.add_argument("--table-mask", default="roi", help="region of the summary table")
    _train_options(s, show_defaults)
    _protocol_options(s, show_defaults)
    _eval_options(s)
    add_quiet(s, "no progress bars")
    s.set_defaults(func=cmd_sweep)

    r = sub.add_parser("reproduce", help="the paper's experiments end to end: dataset, training, report",
                       formatter_class=DefaultsHelpFormatter, epilog=REPRODUCE_EPILOG,
                       description="Generate the dataset if missing, train every run once (HB and Pattern, "
                                   "each seed; data efficiency; mixed domain), evaluate across domains and write "
                                   "OUT/report/report.md. Resumable: run it again after an interruption.")
    r.add_argument("config", help="reproduce config (TOML), e.g. configs/reproduce_cpu.toml")
    r.add_argument("--out", default=None, metavar="DIR", help="output folder (default: out/<config name>)")
    add_quiet(r, "no progress bars")
    r.set_defaults(func=cmd_reproduce)

    _learn_pattern_parser(sub)
    return parser


def _learn_pattern_parser(sub) -> None:
    from .learn_config import __doc__ as config_doc
    lp = sub.add_parser("learn-pattern", help="learn the HD module's control matrix P jointly with the depth network",
                        formatter_class=argparse.RawDescriptionHelpFormatter, description=LEARN_DESCRIPTION,
                        epilog="config (TOML):\n" + config_doc.split("\n", 1)[1] + LEARN_EPILOG)
    lp.add_argument("config", help="learn-pattern config (TOML), e.g. configs/learn_pattern_cpu.toml")
    lp.add_argument("--out", default=None, metavar="DIR", help="output folder (default: out/<config name>)")
    add_quiet(lp, "no line per epoch")
    lp.set_defaults(func=cmd_learn_pattern)


# -- commands --------------------------------------------------------------------------------
def _config(args, argv):
    """TrainConfig from the preset plus the options given on the command line."""
    from .losses import parse_loss_spec
    from .masks import parse_box
    from .train import TrainConfig
    given = vars(build_parser(show_defaults=False).parse_args(argv))
    given = {k: v for k, v in given.items() if k in TrainConfig.__dataclass_fields__ or k in ("preset", "loss", "roi")}
    given.pop("root", None)
    preset = given.pop("preset", "paper")
    if "loss" in given:
        given["loss"] = parse_loss_spec(given["loss"])
    if "roi" in given:
        given["roi_box"] = parse_box(given.pop("roi"))
    if "model_kwargs" in given:
        given["model_kwargs"] = dict(given["model_kwargs"])
    given.pop("func", None)
    cfg = TrainConfig.from_preset(preset, root=args.root, progress=not args.quiet, **given)
    cfg.check()
    return cfg


def _eval_opts(args, max_depth: float | None = None):
    from .evaluate import EvalOptions
    from .masks import parse_box
    edges = []
    if args.bin_size <= 0:
        from .errors import LedDepthError
        raise LedDepthError(f"bin size must be positive, not {args.bin_size}")
    max_d = max_depth or getattr(args, "max_depth", None) or 100.0
    x = 0.0
    while x < max_d - 1e-9:
        edges.append(x)
        x += args.bin_size
    edges.append(max_d)
    return EvalOptions(masks=tuple(args.masks), reduction=args.reduction, bin_edges=tuple(edges),
                       bin_mask=args.bin_mask, batch_size=args.eval_batch_size, workers=args.eval_workers,
                       device=args.device, roi_box=parse_box(args.roi), sky_mask=args.sky_mask,
                       n_examples=args.examples, progress=not args.quiet)


def cmd_train(args, argv):
    from .train import train
    cfg = _config(args, argv)
    res = train(cfg)
    if res["rank"] == 0:
        print(f"best epoch {res['best_epoch']}: validation RMSE {res['best_rmse']:.4f} m -> {res['best']}"
              + (f" ({res['world']} processes)" if res["world"] > 1 else ""))
    return 0


def cmd_eval(args, argv):
    from .evaluate import evaluate_checkpoint
    from .protocol import Protocol
    from .tables import markdown
    from .train import load_checkpoint
    ck = load_checkpoint(args.checkpoint)
    c = ck["config"]
    opts = _eval_opts(args, args.max_depth or c["max_depth"])
    proto = Protocol(crop=c["crop"] if args.crop is None else args.crop, size=c["size"] if args.size is None else args.size,
                     max_depth=args.max_depth or c["max_depth"], depth_resize=args.depth_resize or c["depth_resize"],
                     sky_mask=args.sky_mask)
    illum = args.illumination or c["train_illumination"]
    res = evaluate_checkpoint(args.checkpoint, args.root, illum, args.test_split, out=args.out, opts=opts,
                              protocol=proto, label=f"{c['train_illumination']}→{illum}")
    from .evaluate import REGION_LABEL
    print(markdown([(REGION_LABEL[k], m) for k, m in res["metrics"].items()], label="Region", bold=False), end="")
    if args.out:
        print(f"tables and figures in {args.out}")
    return 0


def cmd_sweep(args, argv):
    from .sweep import sweep
    from .tables import markdown
    cfg = _config(args, argv)
    values = args.values
    if values and args.kind in ("fraction", "mix"):
        values = [_fraction(v) for v in values]
    res = sweep(args.kind, cfg, cfg.out, illuminations=tuple(args.illuminations), values=values,
                opts=_eval_opts(args), table_mask=args.table_mask, test_split=args.test_split)
    print(markdown(res["rows"], label="Run"), end="")
    return 0


def error_line(exc: BaseException) -> str:
    """The user's line of an error, also when a DataLoader worker raised it.

    torch re-raises a worker's exception in the main process with the worker's whole traceback
    as its message ("Caught X in DataLoader worker process N.\nOriginal Traceback ...\n
    module.X: the message", its line breaks escaped by LedsimError); the message the worker
    raised is the traceback's last line.
    """
    text = str(exc)
    if "\\nOriginal Traceback" not in text:   # LedsimError shows line breaks escaped
        return text
    last = [line for line in text.split("\\n") if line.strip()][-1]
    head, sep, msg = last.partition(": ")
    return msg if sep and head.rsplit(".", 1)[-1] == type(exc).__name__ else last


def cmd_reproduce(args, argv):
    from pathlib import Path

    from .reproduce import reproduce
    from .reproduce_config import load_config
    cfg = load_config(args.config)
    out = Path(args.out) if args.out else Path("out") / cfg.name
    summary = reproduce(cfg, out, progress=not args.quiet, log=lambda m: print(m, file=sys.stderr))
    print((out / "report" / "report.md").read_text(), end="")
    return 0 if summary["complete"] else 1


def cmd_learn_pattern(args, argv):
    from pathlib import Path

    from .learn import learn_pattern
    from .learn_config import load_learn_config
    cfg = load_learn_config(args.config)
    out = Path(args.out) if args.out else Path("out") / Path(args.config).stem
    res = learn_pattern(cfg, out, log=(lambda m: None) if args.quiet else (lambda m: print(m, file=sys.stderr)))
    g = res["glare"]
    print(f"{res['pattern']}: energy {res['energy']:.4f} (budget {res['budget']:.4f}), zone III worst "
          f"{g['zone_III_worst_cd']} cd, B50L {g['B50L_cd']} cd (P = 0: {res['glare_at_P0']['zone_III_worst_cd']}, "
          f"{res['glare_at_P0']['B50L_cd']}), {res['cost_s']['total']:.0f} s; {out / 'result.json'}")
    return 0


def main(argv: list[str] | None = None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    # SIGTERM (kill / a scheduler's stop) ends like Ctrl-C: last.pt stays
    return run_main(build_parser(), argv, "led-depth", call=lambda args: args.func(args, argv), error_text=error_line)


if __name__ == "__main__":
    sys.exit(main())

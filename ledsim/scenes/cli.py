"""``ledsim scene list|generate|annotate``: procedural night road scenes (see docs/scenes.md)."""
from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np

from ..errors import LedsimError
from ..headlight import parse_illumination
from ..io import atomic_write_text, ensure_writable_dir, read_png
from ..semantics import instance_numbers, load_sidecar, resolve_labels
from .annotations import compute_annotations, to_coco, to_kitti, write_annotations
from .export import write_frame
from .frame import generate_frame
from .maps import DESCRIPTIONS, MAP_NAMES, split_of
from .user_assets import scan


def _file_stem(text: str) -> str:
    """A file name without a folder: --name must not write outside OUT or into a subfolder of it."""
    if not text or text.startswith(".") or "/" in text or "\\" in text or "\0" in text:
        raise argparse.ArgumentTypeError(f"expected a plain file stem like 'scene', not {text!r}")
    return text


def register(subparsers):
    p = subparsers.add_parser("scene", help="procedural night road scenes: list maps, generate frames, annotate renders",
                              description="ledsim scene list|generate|annotate: procedural night road scenes "
                                          "(see docs/scenes.md).")
    sub = p.add_subparsers(dest="scene_command", metavar="SUBCOMMAND")
    lp = sub.add_parser("list", help="the five maps with their split and character")
    lp.set_defaults(func=_list)
    gp = sub.add_parser("generate", help="write frame(s) as Mitsuba XML + PLY meshes + labels",
                        description="Write frame INDEX (and the next COUNT-1) of MAP under SEED: "
                                    "OUT/scene.xml, OUT/meshes/*.ply, OUT/scene.labels.json. With --count > 1 "
                                    "each frame goes to OUT/<map>_s<seed>_<index>/.")
    gp.add_argument("map", metavar="MAP", help="map name ('ledsim scene list' shows them)")
    gp.add_argument("--seed", type=int, default=0, help="random seed of the map's frames (default 0)")
    gp.add_argument("--index", type=int, default=0, help="first frame index under SEED (default 0)")
    gp.add_argument("--count", type=int, default=1, help="number of consecutive frames to write (default 1)")
    gp.add_argument("--out", required=True, metavar="DIR", help="output folder")
    gp.add_argument("--name", type=_file_stem, default="scene", help="XML file stem, a plain name (default: scene)")
    gp.add_argument("--sky", choices=["night", "uniform"], default="night",
                    help="night: a dark sky seen + a hidden fill for the ambient (default); uniform: the old "
                         "constant sky of radiance lux/pi (NSDD-like)")
    gp.add_argument("--assets", metavar="DIR", help="user meshes: DIR/<class>/*.obj|ply|glb (+ optional .json)")
    gp.set_defaults(func=_generate)
    ap = sub.add_parser("annotate", help="2D/3D boxes, occlusion, COCO and KITTI from a 'ledsim render' output",
                        description="Read RENDER_DIR/{instance,semantic}_segmentation.png and camera_params.json "
                                    "plus the scene's labels file; write bounding_box_2d_tight/loose, "
                                    "bounding_box_3d, occlusion JSON, coco.json and kitti.txt into RENDER_DIR "
                                    "(or --out).")
    ap.add_argument("render_dir", metavar="RENDER_DIR", help="a 'ledsim render' output folder")
    ap.add_argument("--labels", required=True, metavar="SCENE.labels.json",
                    help="the labels file 'ledsim scene generate' wrote beside the scene's XML")
    ap.add_argument("--out", metavar="DIR", help="where to write the annotations (default: RENDER_DIR)")
    ap.set_defaults(func=_annotate)
    p.set_defaults(func=lambda args: (p.print_help(), 2)[1])


def _list(args):
    for name in MAP_NAMES:
        print(f"{name:11s} {split_of(name):5s} {DESCRIPTIONS[name]}")
    return 0


def _generate(args):
    if args.map not in MAP_NAMES:
        raise LedsimError(f"unknown map {args.map!r} (known: {', '.join(MAP_NAMES)})")
    if args.count < 1:
        raise LedsimError("--count must be >= 1")
    user = None
    if args.assets:
        user = scan(args.assets)
    out = ensure_writable_dir(args.out)
    for k in range(args.index, args.index + args.count):
        frame = generate_frame(args.map, args.seed, k, user_assets=user, sky=args.sky)
        target = out if args.count == 1 else out / f"{args.map}_s{args.seed}_{k:06d}"
        xml = write_frame(frame, target, args.name)
        print(f"{xml}  ({len(frame.shapes)} shapes, {len(frame.objects)} objects, "
              f"{len(frame.lamps)} lamp projectors, ambient {frame.ambient_lux:.2f} lx)")
    return 0


def _annotate(args):
    rdir = Path(args.render_dir)
    labels_path = Path(args.labels)
    try:
        labels = json.loads(labels_path.read_text(encoding="utf-8"))
        cam = json.loads((rdir / "camera_params.json").read_text(encoding="utf-8"))
    except (OSError, ValueError) as exc:
        raise LedsimError(f"cannot read inputs ({exc})") from None
    inst = read_png(rdir / "instance_segmentation.png")
    sem = read_png(rdir / "semantic_segmentation.png")
    xml = labels_path.with_name(labels_path.name.replace(".labels.json", ".xml"))
    numbers = instance_numbers(resolve_labels(list(labels["shapes"]), load_sidecar(xml)))
    ann = compute_annotations(np.asarray(inst), np.asarray(sem), {v: k for k, v in numbers.items()},
                              labels["objects"], cam)
    out = Path(args.out) if args.out else rdir
    write_annotations(out, ann)
    # the image the boxes belong to: its path relative to the render folder (the first illumination's)
    image = f"{parse_illumination(cam['illuminations'][0]).name}/ldr_color.png"
    atomic_write_text(out / "coco.json", json.dumps(to_coco([{"file_name": image, "annotations": ann,
                                                              "instance_seg": np.asarray(inst)}])) + "\n")
    atomic_write_text(out / "kitti.txt", to_kitti(ann, labels["objects"]))
    print(f"{out}: {len(ann['bounding_box_2d_tight']['data'])} visible objects")
    return 0

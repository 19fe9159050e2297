"""``ledsim dataset stats`` (counts, class / depth histograms, luminance) and ``preview`` (contact sheet)."""
from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from ..errors import LedsimError
from ..road_glare import summarise_eyes
from ..io import atomic_write_bytes, read_exr, read_png
from ..render.preview import depth_colorbar, depth_rgb, illumination_title, png_bytes, shrink
from ..semantics import CLASSES
from . import layout
from .generate import read_header
from .manifest import read_manifest

DEPTH_BINS_M = [0, 5, 10, 20, 40, 60, 80, 100, float("inf")]


def _entries(root: Path):
    header = read_header(root)
    entries, _ = read_manifest(root)
    return header, entries


def _sample(entries: list, n: int) -> list:
    if n <= 0 or not entries:
        return []
    if len(entries) <= n:
        return entries
    idx = np.linspace(0, len(entries) - 1, n).round().astype(int)
    return [entries[i] for i in sorted(set(idx.tolist()))]


def dataset_stats(root, *, max_frames: int = 200) -> dict:
    root = Path(root)
    header, entries = _entries(root)
    folders = list(header["illuminations"])
    first = folders[0]
    counts: dict = {}
    for f in folders:
        for split_dir in sorted((root / f).glob("*")):
            for map_dir in sorted(p for p in split_dir.iterdir() if p.is_dir()):
                counts.setdefault(f, {}).setdefault(split_dir.name, {})[map_dir.name] = \
                    len(list((map_dir / "ldr_color").glob("*.png")))
    lum = {f: [r["luminance_cd_m2"][f]["mean"] for r in entries if f in r.get("luminance_cd_m2", {})] for f in folders}
    render = {f: [r["stats"]["render_s"][f] for r in entries] for f in folders}
    classes = np.zeros(len(CLASSES), np.int64)
    depth_hist = np.zeros(len(DEPTH_BINS_M) - 1, np.int64)
    sky = 0
    lit = []
    pixels = 0
    sample = _sample(entries, max_frames)
    for r in sample:
        sem = read_png(layout.frame_path(root, first, r["split"], r["map"], "semantic_segmentation", r["index"]))
        classes += np.bincount(sem.ravel(), minlength=len(CLASSES))[:len(CLASSES)]
        d = read_exr(layout.frame_path(root, first, r["split"], r["map"], "distance_to_image_plane", r["index"]))["Y"]
        finite = np.isfinite(d)
        sky += int((~finite).sum())
        depth_hist += np.histogram(d[finite], bins=DEPTH_BINS_M)[0]
        uv = read_exr(layout.frame_path(root, first, r["split"], r["map"], "headlight_uv", r["index"]))
        lit.append(float(uv["visible"].mean()))
        pixels += d.size
    glare = _glare_summary(root, folders, sample)
    return {
        "glare": glare,
        "root": str(root), "frames": len(entries), "illuminations": header["illuminations"], "counts": counts,
        "sampled_frames": len(sample),
        "classes": {name: float(classes[i] / pixels) for i, (name, _) in enumerate(CLASSES) if pixels and classes[i]},
        "depth_m": {"bins": [f"{a:g}-{b:g}" for a, b in zip(DEPTH_BINS_M[:-1], DEPTH_BINS_M[1:])],
                    "fraction": [float(x / pixels) if pixels else 0.0 for x in depth_hist],
                    "sky_fraction": float(sky / pixels) if pixels else 0.0},
        "luminance_cd_m2": {f: {"mean": float(np.mean(v)) if v else None, "min": float(np.min(v)) if v else None,
                                "max": float(np.max(v)) if v else None} for f, v in lum.items()},
        "hd_module_lit_fraction": float(np.mean(lit)) if lit else None,
        "render_s_mean": {f: float(np.mean(v)) if v else None for f, v in render.items()},
        "bytes": int(sum(sum(fi["bytes"] for fi in r["files"].values()) for r in entries)),
    }


def _glare_summary(root: Path, folders: list, sample: list) -> dict:
    """Per illumination folder: eye counts, eyes over each glare rule, extremes (ledsim.road_glare)."""
    out = {}
    for f in folders:
        eyes, frames = [], 0
        for r in sample:
            p = layout.frame_path(root, f, r["split"], r["map"], "glare", r["index"])
            if p.is_file():   # datasets made before glare files existed have none
                eyes += json.loads(p.read_text(encoding="utf-8"))["eyes"]
                frames += 1
        if frames:
            out[f] = {"frames": frames, **summarise_eyes(eyes)}
    return out


def format_stats(st: dict) -> str:
    lines = [f"{st['root']}: {st['frames']} frames, illuminations "
             + ", ".join(f"{k} = {v}" for k, v in st["illuminations"].items())]
    for f, splits in st["counts"].items():
        for split, maps in splits.items():
            lines.append(f"  {f}/{split}: " + ", ".join(f"{m} {n}" for m, n in maps.items()))
    lines.append(f"classes (pixel fraction, {st['sampled_frames']} frames): "
                 + ", ".join(f"{k} {v:.3f}" for k, v in sorted(st["classes"].items(), key=lambda kv: -kv[1])))
    d = st["depth_m"]
    lines.append("depth (m, pixel fraction): " + ", ".join(f"{b} {x:.3f}" for b, x in zip(d["bins"], d["fraction"]))
                 + f", sky {d['sky_fraction']:.3f}")
    lines.append("mean luminance (cd/m^2): " + ", ".join(
        f"{k} {v['mean']:.4g} [{v['min']:.3g}, {v['max']:.3g}]" for k, v in st["luminance_cd_m2"].items()
        if v["mean"] is not None))
    if st["hd_module_lit_fraction"] is not None:
        lines.append(f"pixels in the HD module's field and unshadowed: {st['hd_module_lit_fraction']:.3f}")
    lines.append("mean render time (s): " + ", ".join(f"{k} {v:.3f}" for k, v in st["render_s_mean"].items()
                                                    if v is not None))
    for f, g in st.get("glare", {}).items():
        lines.append(f"glare {f} ({g['frames']} frames): {g['eyes']} road-user eyes, {g['lit_eyes']} lit, over "
                     + ", ".join(f"{k} {n}" for k, n in g["exceeding"].items())
                     + f"; max {g['max_intensity_cd']:,.0f} cd, {g['max_illuminance_lx']:.3g} lx")
    lines.append(f"files listed (a hard-linked file counted once per path): {st['bytes'] / 1e6:.1f} MB")
    return "\n".join(lines)


def contact_sheet(root, out, *, frames: int = 8, tile_width: int = 320) -> None:
    """Rows of frames, each labelled split/map/index: every illumination's ldr_color, then the
    z-depth (turbo, log scale, colour bar in metres); columns titled."""
    import matplotlib   # heavy: loaded only to draw a figure

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt   # after the Agg backend is chosen

    root = Path(root)
    header, entries = _entries(root)
    sample = _sample(entries, frames)
    if not sample:
        raise LedsimError("no finished frames to preview", source=str(root))
    folders = list(header["illuminations"])
    rows = []
    for r in sample:
        tiles = [read_png(layout.frame_path(root, f, r["split"], r["map"], "ldr_color", r["index"]))[..., :3]
                 for f in folders]
        d = read_exr(layout.frame_path(root, folders[0], r["split"], r["map"], "distance_to_image_plane", r["index"]))["Y"]
        rows.append((f"{r['split']}/{r['map']}/{r['index']}", [shrink(t, tile_width) for t in tiles + [depth_rgb(d)]]))
    h, w = rows[0][1][-1].shape[:2]
    tile_h = tile_width * h / w   # tiles drawn tile_width pixels wide, small frames enlarged
    fig, axes = plt.subplots(len(rows), len(folders) + 1, squeeze=False, dpi=100,
                             figsize=((len(folders) + 1) * tile_width / 100 + 0.4, len(rows) * (tile_h / 100 + 0.1) + 1.0))
    titles = [f"{f}: {illumination_title(header['illuminations'][f])}" for f in folders] + ["z-depth [m]"]
    for i, (label, tiles) in enumerate(rows):
        for j, (ax, tile) in enumerate(zip(axes[i], tiles)):
            ax.imshow(tile, interpolation="nearest")
            ax.set_xticks([]), ax.set_yticks([])
            if i == 0:
                ax.set_title(titles[j], fontsize=9)
        axes[i][0].set_ylabel(label, fontsize=8)
    fig.subplots_adjust(left=0.04, right=0.995, top=0.96, bottom=0.08, wspace=0.02, hspace=0.04)
    last = axes[-1][-1].get_position()   # the bar in the bottom margin: every row keeps its tile size
    depth_colorbar(fig, cax=fig.add_axes([last.x0, last.y0 * 0.45, last.width, last.y0 * 0.15]))
    atomic_write_bytes(out, png_bytes(fig))
    plt.close(fig)

"""Same seed, same outputs across refactors: every output file of three tiny runs against references
recorded before a change, compared by *decoded content* so that another CPU or another OpenEXR /
PNG encoder version does not fail a landing; plus a same-machine bytes test.

The three runs: `ledsim render` of scenes/wall.xml under a checker pattern and the high beams,
a two-frame procedural `ledsim dataset generate`, and `ledsim scene generate` (XML, PLY, labels).
The scalar variant is used: scalar and LLVM ray-triangle code may differ on grazing rays.

What is compared, per file (``reference_of``):

* images (``tests/data/golden_<run>.npz``, the decoded arrays, 32x18: a few kB):
  - labels (segmentation and instance PNGs): exact;
  - 8-bit colour PNGs (``ldr_color``, ``preview``): within 1 DN, a quantisation of float values;
  - EXR channels (cd/m^2, metres, unit normals, HD-module pixel coordinates; the exported
    scene's large projector textures by their row and column sums, ``profile``): NaN and inf at the
    same pixels, the finite values within ``|a - b| <= ATOL + RTOL |b|``, except at most
    ``OUTLIER_FRACTION`` of the pixels (at least one). Why: the files are losslessly compressed,
    so an encoder change alone leaves the decoded values equal; but the values are computed in
    float32 by code that another CPU or compiler contracts differently (FMA or not, libm's last
    bit), which moves a result by a few ulps - RTOL = 1e-4 is ~1000 float32 ulps, room for those
    differences compounding along a path of a few dozen operations - and a ray that grazes an
    edge may then hit the other triangle, changing one pixel wholesale (the outliers). A real
    change of output (another spp, seed, pattern) moves most pixels by the Monte Carlo noise,
    far beyond RTOL: ``test_comparison_*`` check both sides on perturbed arrays.
* everything else (``tests/data/golden.json``): the sha256 of its content - JSON parsed and
  dumped with sorted keys, the software versions it records left out (``VERSION_KEYS``: they
  are the facts that may differ between machines); the manifest without each frame's "stats"
  (wall-clock times, worker pid); PLY, XML and other files by their bytes. The dataset's lock
  file is left out.

``test_same_machine_same_bytes`` runs the render a second time and requires identical bytes of
every file: the promise "same seed, same bytes" on one machine.

Re-record (only for a change meant to alter outputs):
  PYTHONPATH=. python tests/test_golden.py --record
"""
from __future__ import annotations

import hashlib
import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

sys.path.insert(0, str(Path(__file__).resolve().parent))
from ledsim_testing import PHOTOMETRY, REPO, SCENES, write_rig  # noqa: E402

DATA = Path(__file__).resolve().parent / "data"
GOLDEN = DATA / "golden.json"
RUNS = ("render", "dataset", "scene")
NOT_COMPARED = {".ledsim-dataset.lock"}
VERSION_KEYS = {"versions", "made_with"}        # camera_params.json, dataset.json
COLOUR_PNG_DIRS = {"ldr_color"}
COLOUR_PNG_FILES = {"ldr_color.png", "preview.png"}
RTOL, ATOL, OUTLIER_FRACTION = 1e-4, 1e-6, 0.005
COLOUR_PNG_DN = 1
MAX_STORED_VALUES = 4096     # larger float images (the scene's projector textures) are kept as profiles

DATASET_TOML = """\
name = "golden"
seed = 0
frames_per_map = 1
width = 32
height = 18
spp = 1
max_depth = 3
rig = "nsdd"
[illuminations]
HB = "hb"
Pattern = "checker0.5"
[[maps]]
name = "urban_grid"
split = "train"
map = "urban_grid"
[[maps]]
name = "rural"
split = "val"
map = "rural"
"""


def _ledsim(*args, cwd: Path) -> None:
    env = dict(os.environ, PYTHONPATH=str(REPO))
    proc = subprocess.run([sys.executable, "-m", "ledsim", *map(str, args)], cwd=cwd, env=env,
                          capture_output=True, text=True, timeout=600)
    assert proc.returncode == 0, proc.stderr


# ----------------------------------------------------------------------------- what a file holds

def _without_versions(value):
    if isinstance(value, dict):
        return {k: _without_versions(v) for k, v in value.items() if k not in VERSION_KEYS}
    if isinstance(value, list):
        return [_without_versions(v) for v in value]
    return value


def _text_content(path: Path) -> bytes:
    if path.name == "manifest.jsonl":
        lines = [{k: v for k, v in json.loads(line).items() if k != "stats"}
                 for line in path.read_text().splitlines()]
        lines = [_without_versions(d) for d in sorted(lines, key=lambda d: d["frame"])]
        return "\n".join(json.dumps(d, sort_keys=True) for d in lines).encode()
    if path.suffix == ".json":
        return json.dumps(_without_versions(json.loads(path.read_text())), sort_keys=True).encode()
    return path.read_bytes()


def image_kind(name: str) -> str | None:
    """'float' (EXR), 'colour' (8-bit colour PNG), 'label' (other PNG) or None (not an image)."""
    p = Path(name)
    if p.suffix == ".exr":
        return "float"
    if p.suffix == ".png":
        return "colour" if p.name in COLOUR_PNG_FILES or COLOUR_PNG_DIRS & set(p.parts) else "label"
    return None


def decoded_images(path: Path, name: str) -> dict[str, np.ndarray]:
    """``name::channel`` -> array for an image file (one entry ``name::`` for a PNG)."""
    from ledsim.io.images import read_exr, read_png

    if image_kind(name) == "float":
        out = {}
        for ch, a in read_exr(path).items():
            a = np.asarray(a)
            if a.size <= MAX_STORED_VALUES:
                out[f"{name}::{ch}"] = a
            else:
                out[f"{name}::{ch}::profile"] = profile(a)
        return out
    return {f"{name}::": np.asarray(read_png(path))}


def profile(a: np.ndarray) -> np.ndarray:
    """A large float image, summed along each row and each column (NaN / inf as 0), then its NaN
    and inf counts: what a change of the image changes, in a few hundred numbers."""
    finite = np.where(np.isfinite(a), a, 0.0).astype(np.float64)
    return np.concatenate([finite.sum(axis=1), finite.sum(axis=0), [np.isnan(a).sum(), np.isinf(a).sum()]])


def reference_of(root: Path) -> tuple[dict[str, str], dict[str, np.ndarray]]:
    """(sha256 of the content of every non-image file, decoded arrays of every image) under ``root``."""
    digests, images = {}, {}
    for p in sorted(root.rglob("*")):
        name = p.relative_to(root).as_posix()
        if not p.is_file() or p.name in NOT_COMPARED:
            continue
        if image_kind(name):
            images.update(decoded_images(p, name))
        else:
            digests[name] = hashlib.sha256(_text_content(p)).hexdigest()
    return digests, images


# ----------------------------------------------------------------------------- how arrays compare

def array_difference(key: str, got: np.ndarray, ref: np.ndarray) -> str | None:
    """Why ``got`` is not ``ref`` under the rules of the module docstring, or None when it matches."""
    if got.shape != ref.shape or got.dtype != ref.dtype:
        return f"{key}: {got.dtype}{got.shape} vs recorded {ref.dtype}{ref.shape}"
    kind = image_kind(key.split("::")[0])
    if kind == "label":
        n = int(np.count_nonzero(got != ref))
        return f"{key}: {n} label values differ" if n else None
    if kind == "colour":
        dn = int(np.abs(got.astype(np.int64) - ref.astype(np.int64)).max(initial=0))
        return f"{key}: {dn} DN apart (> {COLOUR_PNG_DN})" if dn > COLOUR_PNG_DN else None
    g, r = got.astype(np.float64), ref.astype(np.float64)
    if not (np.array_equal(np.isnan(g), np.isnan(r)) and np.array_equal(np.isposinf(g), np.isposinf(r))
            and np.array_equal(np.isneginf(g), np.isneginf(r))):
        return f"{key}: NaN / inf at other pixels"
    finite = np.isfinite(r)
    off = np.abs(g[finite] - r[finite]) > ATOL + RTOL * np.abs(r[finite])
    allowed = max(1, int(OUTLIER_FRACTION * ref.size))
    n = int(np.count_nonzero(off))
    return f"{key}: {n} values beyond rtol {RTOL:g} / atol {ATOL:g} (> {allowed} allowed)" if n > allowed else None


def image_differences(got: dict[str, np.ndarray], ref: dict[str, np.ndarray]) -> list[str]:
    if sorted(got) != sorted(ref):
        return [f"the set of images / channels changed: {sorted(set(got) ^ set(ref))[:5]}"]
    return [d for k in sorted(ref) if (d := array_difference(k, got[k], ref[k]))]


# ----------------------------------------------------------------------------- the three runs

def run_render(work: Path, out: Path) -> Path:
    lamp = str(PHOTOMETRY / "high_beam_r112.ies")
    rig = write_rig(work / "rig.toml", width=32, height=18,
                    lamps={"high_beam_left": (lamp, (1.5, 0.7, -0.7)), "high_beam_right": (lamp, (1.5, -0.7, -0.7))})
    _ledsim("render", SCENES / "wall.xml", "--pattern", "checker0.5", "--pattern", "hb", "--spp", "2",
            "--rig", rig, "--variant", "scalar_rgb", "--exposure", "5", "--no-preview", "--quiet", "--out", out,
            cwd=work)   # the rig's fixed white point, as the references were recorded before --exposure auto
    return out


def produce(work: Path) -> Path:
    """Run the three commands in ``work``, each into ``work/<run>``."""
    run_render(work, work / "render")
    (work / "ds.toml").write_text(DATASET_TOML)
    _ledsim("dataset", "generate", work / "ds.toml", "--out", work / "dataset", "--variant", "scalar_rgb",
            "--workers", "1", "--no-progress", cwd=work)
    _ledsim("scene", "generate", "urban_grid", "--seed", "3", "--index", "1", "--out", work / "scene", cwd=work)
    return work


def _npz(run: str) -> Path:
    return DATA / f"golden_{run}.npz"


@pytest.fixture(scope="module")
def produced(tmp_path_factory):
    return produce(tmp_path_factory.mktemp("golden"))


@pytest.mark.parametrize("run", RUNS)
def test_outputs_match_recorded_content(produced, run):
    digests, images = reference_of(produced / run)
    expected = json.loads(GOLDEN.read_text())[run]
    assert sorted(digests) == sorted(expected), "the set of non-image output files changed"
    changed = [name for name in expected if digests[name] != expected[name]]
    assert not changed, f"{len(changed)} output files changed content, e.g. {changed[:5]}"
    with np.load(_npz(run)) as ref:
        diffs = image_differences(images, dict(ref))
    assert not diffs, f"{len(diffs)} images differ: {diffs[:5]}"


def test_same_machine_same_bytes(produced, tmp_path):
    again = run_render(tmp_path, tmp_path / "render")
    first = {p.relative_to(produced / "render").as_posix(): p.read_bytes()
             for p in sorted((produced / "render").rglob("*")) if p.is_file()}
    second = {p.relative_to(again).as_posix(): p.read_bytes() for p in sorted(again.rglob("*")) if p.is_file()}
    assert sorted(first) == sorted(second)
    assert [n for n in first if first[n] != second[n]] == []


def test_outputs_record_their_software_versions(produced):
    from ledsim.versions import package_versions

    params = json.loads((produced / "render" / "camera_params.json").read_text())
    header = json.loads((produced / "dataset" / "dataset.json").read_text())
    assert params["versions"] == header["made_with"] == package_versions()
    assert {"ledsim", "mitsuba", "drjit", "numpy", "OpenEXR", "python"} <= set(params["versions"])


# ----------------------------------------------------------------------------- the comparison itself

def _golden_like(rng):
    depth = rng.uniform(2.0, 40.0, (18, 32)).astype(np.float32)
    depth[0, :4] = np.inf
    uv = rng.uniform(0, 132, (18, 32)).astype(np.float32)
    uv[0, :4] = np.nan
    return {"hb/hdr_color.exr::R": rng.gamma(2.0, 0.5, (18, 32)).astype(np.float32),
            "distance_to_camera.exr::Y": depth, "headlight_uv.exr::U": uv,
            "instance_segmentation.png::": rng.integers(0, 9, (18, 32)).astype(np.uint16),
            "hb/ldr_color.png::": rng.integers(0, 256, (18, 32, 3)).astype(np.uint8)}


def test_comparison_accepts_cpu_level_differences():
    rng = np.random.default_rng(1)
    ref = _golden_like(rng)
    got = {k: v.copy() for k, v in ref.items()}
    for k in ("hb/hdr_color.exr::R", "distance_to_camera.exr::Y", "headlight_uv.exr::U"):
        got[k] = (got[k] * (1 + rng.uniform(-3e-5, 3e-5, got[k].shape))).astype(np.float32)   # ~250 ulps
    got["hb/hdr_color.exr::R"][5, 7] *= 3.0           # one grazing-ray pixel
    ldr = got["hb/ldr_color.png::"].astype(int)
    got["hb/ldr_color.png::"] = np.clip(ldr + rng.integers(-1, 2, ldr.shape), 0, 255).astype(np.uint8)
    assert image_differences(got, ref) == []


def test_comparison_rejects_a_real_change():
    rng = np.random.default_rng(2)
    ref = _golden_like(rng)
    # another seed or spp: every pixel moves by Monte Carlo noise (here 1 %)
    noisy = dict(ref, **{"hb/hdr_color.exr::R": (ref["hb/hdr_color.exr::R"]
                                                  * rng.normal(1, 0.01, (18, 32))).astype(np.float32)})
    assert [d.split(":")[0] for d in image_differences(noisy, ref)] == ["hb/hdr_color.exr"]
    labels = ref["instance_segmentation.png::"].copy()
    labels[3, 3] += 1
    assert image_differences(dict(ref, **{"instance_segmentation.png::": labels}), ref)
    sky = ref["distance_to_camera.exr::Y"].copy()
    sky[0, 0] = 40.0                                  # a sky pixel that now hits something
    assert image_differences(dict(ref, **{"distance_to_camera.exr::Y": sky}), ref)
    ldr = ref["hb/ldr_color.png::"].copy()
    ldr[0, 0, 0] = (int(ldr[0, 0, 0]) + 2) % 256
    assert image_differences(dict(ref, **{"hb/ldr_color.png::": ldr}), ref)
    assert image_differences({k: v for k, v in ref.items() if "uv" not in k}, ref)


if __name__ == "__main__" and sys.argv[1:] == ["--record"]:
    import tempfile

    with tempfile.TemporaryDirectory() as tmp:
        root = produce(Path(tmp))
        golden = {}
        for run in RUNS:
            golden[run], images = reference_of(root / run)
            np.savez_compressed(_npz(run), **images)
        GOLDEN.write_text(json.dumps(golden, indent=1, sort_keys=True) + "\n")
    print(f"recorded {GOLDEN} and {', '.join(_npz(r).name for r in RUNS)}")

"""Property-based fuzzing (hypothesis) of everything that reads user input.

The property everywhere: any input either gives a valid result or a LedsimError whose message is
one line -- never another exception (a traceback for the user). Where a result comes back it is
checked too (finite photometry, matrices in [0, 1], layout names that round-trip). Example counts
are sized so the whole file runs in well under a minute on one core.
"""
from __future__ import annotations

import copy
import dataclasses
import json
import math
import string
import tomllib
from pathlib import Path

import numpy as np
import pytest

hypothesis = pytest.importorskip("hypothesis")
from hypothesis import HealthCheck, example, given, settings, strategies as st  # noqa: E402

from ledsim.errors import LedsimError  # noqa: E402

REPO = Path(__file__).resolve().parents[1]


def fuzz(n: int):
    """n examples, no deadline (a loaded CI machine), no example database written into the repo;
    the fixtures used with @given (tmp folders, capsys) are safe to share between examples."""
    return settings(max_examples=n, deadline=None, database=None,
                    suppress_health_check=[HealthCheck.too_slow, HealthCheck.function_scoped_fixture])


FAST = fuzz(200)


def one_line(exc: LedsimError) -> None:
    assert "\n" not in str(exc) and str(exc).strip(), repr(str(exc))


def accepted(fn, *args, **kw):
    """``fn``'s result, or None once its LedsimError is checked to be one line (any other
    exception fails the test)."""
    try:
        return fn(*args, **kw)
    except LedsimError as exc:
        one_line(exc)
        return None


# Values a TOML file can hold, including the awkward ones (nan, inf, huge, empty, nested).
scalars = st.one_of(st.integers(-2 ** 63, 2 ** 63 - 1), st.floats(allow_nan=True, allow_infinity=True),
                    st.booleans(), st.text(max_size=12), st.sampled_from(["", "hb", "checker0.5", "nsdd", "dmd",
                                                                           "train", "town01", "x.xml"]))
values = st.recursive(scalars, lambda inner: st.one_of(st.lists(inner, max_size=3),
                                                       st.dictionaries(st.text(max_size=6), inner, max_size=3)),
                      max_leaves=6)


def mutate(base: dict, draw_paths, new_values):
    """``base`` with the values at some key paths replaced (or the keys removed / added)."""
    data = copy.deepcopy(base)
    for path, value in zip(draw_paths, new_values):
        node = data
        for key in path[:-1]:
            if isinstance(node, dict) and key in node and isinstance(node[key], (dict, list)):
                node = node[key]
            elif isinstance(node, list) and isinstance(key, int) and key < len(node):
                node = node[key]
            else:
                break
        if any(not isinstance(k, (str, int)) for k in path):
            continue
        if not _reached(data, path[:-1], node):
            continue   # the path no longer exists (an earlier edit replaced a table): TOML keys are strings
        last = path[-1]
        if isinstance(node, dict):
            if value is _REMOVE:
                node.pop(last, None)
            else:
                node[last] = value
        elif isinstance(node, list) and isinstance(last, int) and last < len(node) and value is not _REMOVE:
            node[last] = value
    return data


_REMOVE = object()


def _reached(data, path, node) -> bool:
    for key in path:
        try:
            data = data[key]
        except (KeyError, IndexError, TypeError):
            return False
    return data is node


def key_paths(d, prefix=()):
    out = []
    if isinstance(d, dict):
        for k, v in d.items():
            out.append(prefix + (k,))
            out += key_paths(v, prefix + (k,))
    elif isinstance(d, list):
        for i, v in enumerate(d):
            out.append(prefix + (i,))
            out += key_paths(v, prefix + (i,))
    return out


# -- dataset config ---------------------------------------------------------------------------
DATASET_BASE = {
    "name": "fuzz", "seed": 1, "frames_per_map": 2, "width": 64, "height": 36, "spp": 2,
    "illuminations": {"HB": "hb", "Pattern": "checker0.5"},
    "maps": [{"name": "wall", "split": "train", "scene": str(REPO / "scenes" / "wall.xml"),
              "vary": {"distance": [5.0, 30.0]}}],
}
DATASET_PATHS = key_paths(DATASET_BASE) + [("rig",), ("module",), ("variant",), ("ambient_lux",), ("max_depth",),
                                           ("maps", 0, "map"), ("maps", 0, "params"), ("maps", 0, "frames"), ("share_kernels",),
                                           ("illuminations", "dataset.json"), ("typo",)]


@FAST
@given(st.lists(st.sampled_from(DATASET_PATHS), min_size=1, max_size=3),
       st.lists(st.one_of(values, st.just(_REMOVE)), min_size=3, max_size=3))
def test_dataset_config_parser(tmp_path_factory, paths, new):
    from ledsim.dataset.config import parse_config

    cfg = accepted(parse_config, mutate(DATASET_BASE, paths, new), REPO)
    if cfg is None:
        return
    # accepted: the values that size images and runs are sane, the fingerprint is computable
    assert cfg.width >= 1 and cfg.height >= 1 and cfg.spp >= 1 and cfg.total_frames >= 0
    assert math.isfinite(cfg.ambient_lux) and cfg.ambient_lux >= 0
    assert len(cfg.fingerprint()) == 16
    assert isinstance(cfg.render.share_kernels, bool)


@fuzz(250)
@given(st.binary(max_size=200) | st.text(max_size=200).map(str.encode))
def test_toml_reader_on_arbitrary_bytes(tmp_path_factory, data):
    from ledsim.io.toml import read_toml

    p = tmp_path_factory.mktemp("toml", numbered=True) / "x.toml"
    p.write_bytes(data)
    assert isinstance(accepted(read_toml, p) or {}, dict)


# -- rig config -------------------------------------------------------------------------------
RIG_FILE = REPO / "ledsim" / "data" / "rig_nsdd.toml"
RIG_BASE = tomllib.loads(RIG_FILE.read_text())
RIG_PATHS = key_paths(RIG_BASE) + [("camera", "typo"), ("lamps", "fog"), ("typo",)]


@FAST
@given(st.lists(st.sampled_from(RIG_PATHS), min_size=1, max_size=3),
       st.lists(st.one_of(values, st.just(_REMOVE)), min_size=3, max_size=3))
@example([("hd_module", "preset")], [[], 0, 0])          # found: TypeError from a list as preset name
def test_rig_parser(paths, new):
    from ledsim.rig import _parse_rig

    rig = accepted(_parse_rig, mutate(RIG_BASE, paths, new), RIG_FILE)
    if rig is None:
        return
    cam = rig.camera
    assert cam.width >= 1 and cam.height >= 1 and 0 < cam.fov_h_deg < 180


# The tables that reach the renderer, key by key, with the values that used to get through:
# nan / inf, huge and tiny numbers, negative ones, and 3-vectors holding any of them.
extreme_numbers = st.one_of(st.floats(allow_nan=True, allow_infinity=True),
                            st.sampled_from([0, -1, 1e-300, 1e-9, 1e9, 1e12, 1e300, 2 ** 32, 2 ** 70, 0.5, 100.0]),
                            st.integers(-2 ** 63, 2 ** 63 - 1))
table_values = st.one_of(extreme_numbers, st.lists(extreme_numbers, min_size=3, max_size=3), values)
RENDERED_TABLE_PATHS = [(t, k) for t in ("camera", "sky", "sensor", "glare", "hd_module") for k in RIG_BASE[t]] + \
    [("lamps", "low_beam_left", "offset"), ("lamps", "high_beam_right", "yaw_deg"), ("glare", "core_sigma_px"),
     ("sensor", "fpn_seed"), ("lamps", "low_beam_right", "pitch_deg")]
RIG_GLARE_ON = {**RIG_BASE, "glare": {**RIG_BASE["glare"], "tail_fraction": 0.02, "core_sigma_px": 0.7}}


@fuzz(300)
@given(st.lists(st.sampled_from(RENDERED_TABLE_PATHS), min_size=1, max_size=3),
       st.lists(table_values, min_size=3, max_size=3), st.booleans())
@example([("sensor", "exposure_ms")], [math.inf, 0, 0], False)      # issue 22: rendered, then a JSON traceback
@example([("sensor", "pixel_pitch_um")], [1e300, 0, 0], False)
@example([("glare", "core_sigma_px")], [1e9, 0, 0], True)           # issue 22: a 238 GiB PSF
@example([("glare", "tail_extent_deg")], [1e12, 0, 0], True)
@example([("camera", "position")], [[math.nan, 0, 1.4], 0, 0], False)
@example([("hd_module", "offset")], [[math.inf, 0.7, -0.65], 0, 0], False)
@example([("sky", "zenith_cd_m2")], [math.inf, 0, 0], False)        # issue 22: half the pixels inf / NaN
def test_rendered_tables_are_finite_and_in_range(paths, new, glare_on):
    """Whatever a rig file holds, what the renderer gets is finite and sized for a frame."""
    from ledsim.camera.lens_glare import kernel_radius_px
    from ledsim.rig import _parse_rig

    rig = accepted(_parse_rig, mutate(RIG_GLARE_ON if glare_on else RIG_BASE, paths, new), RIG_FILE)
    if rig is None:
        return
    cam = rig.camera
    for table in (rig.sensor, rig.glare, rig.sky):
        for f in dataclasses.fields(table):
            v = getattr(table, f.name)
            assert not isinstance(v, float) or math.isfinite(v), (f.name, v)
    assert all(math.isfinite(x) and abs(x) <= 1000 for x in cam.position)
    assert all(math.isfinite(x) and abs(x) <= 20 for lamp in (rig.hd_module, *rig.lamps.values()) for x in lamp.offset)
    assert 0.1 <= rig.sensor.pixel_pitch_um <= 100 and 0 < rig.sensor.exposure_ms <= 1e4
    if rig.glare.enabled:
        assert kernel_radius_px(rig.glare, cam.fov_h_deg / cam.width) <= math.hypot(cam.width, cam.height) + 1
    sky = rig.sky.night_sky()
    if sky is not None:
        assert np.isfinite(sky.texture()).all() and np.isfinite(sky.horizontal_illuminance())


# -- photometry -------------------------------------------------------------------------------
@pytest.fixture(scope="module")
def photometry_files(tmp_path_factory):
    from ledsim.photometry import write_ies, write_ldt

    d = tmp_path_factory.mktemp("fuzz_photometry")
    h, v = np.arange(-40, 40.1, 10.0), np.arange(-20, 20.1, 10.0)
    ies = write_ies(d / "a.ies", h, v, np.full((len(h), len(v)), 500.0)) or d / "a.ies"
    g = np.arange(0, 90.1, 15.0)
    ldt = write_ldt(d / "a.ldt", g, np.full((1, len(g)), 300.0), isym=1, mc=1) or d / "a.ldt"
    return {"ies": Path(ies).read_bytes(), "ldt": Path(ldt).read_bytes()}


tokens = st.sampled_from(["0", "-1", "1e309", "nan", "inf", "-inf", "1,5", "", "x", "999999999", "3", "2",
                          "TILT=NONE", "TILT=INCLUDE", "\n", " ", "\x00", "\xff", "1.5e-3"])


def edit_tokens(data: bytes, edits, cut) -> bytes:
    text = data.decode("latin-1")
    parts = text.split(" ") if " " in text else text.split("\n")
    for pos, tok in edits:
        if parts:
            parts[pos % len(parts)] = tok
    out = (" " if " " in text else "\n").join(parts).encode("latin-1", "replace")
    return out[:cut] if cut is not None else out


@pytest.mark.parametrize("kind", ["ies", "ldt"])
@FAST
@given(edits=st.lists(st.tuples(st.integers(0, 10_000), tokens), max_size=4),
       cut=st.one_of(st.none(), st.integers(0, 2000)))
def test_photometry_readers(photometry_files, kind, edits, cut):
    from ledsim.photometry.ies import read_ies
    from ledsim.photometry.ldt import read_ldt

    data = edit_tokens(photometry_files[kind], edits, cut)
    ph = accepted(read_ies if kind == "ies" else read_ldt, f"fuzz.{kind}", data=data, sha256="0" * 64)
    if ph is None:
        return
    cd = np.asarray(ph.candela)
    assert np.isfinite(cd).all() and (cd >= 0).all(), "an accepted file has non-finite or negative candela"


@fuzz(150)
@given(st.binary(max_size=300))
def test_photometry_loader_on_arbitrary_bytes(tmp_path_factory, data):
    from ledsim.photometry import load_photometry

    p = tmp_path_factory.mktemp("ph", numbered=True) / "x.ies"
    p.write_bytes(data)
    accepted(load_photometry, p)


# -- the pattern spec grammar -----------------------------------------------------------------
spec_text = st.text(alphabet=string.ascii_lowercase[:12] + "0123456789.+:-_ e", max_size=16) | \
    st.builds(lambda n, x, tail: f"{n}{x}{tail}", st.sampled_from(["checker", "hlines", "vlines", "full", "image",
                                                                    "hb", "lb", "nope", "scene-lights"]),
              st.one_of(st.just(""), st.floats(allow_nan=True, allow_infinity=True).map(repr), st.text("0123456789.", max_size=6)),
              st.sampled_from(["", "+hb", "+lb", "+checker1", ":x.png", "+", ":"]))


@fuzz(400)
@given(spec_text, st.sampled_from(["nsdd", "dmd"]))
def test_pattern_spec_grammar(spec, module_name):
    from ledsim.headlight import module_preset, parse_illumination, pattern_matrix

    module = module_preset(module_name)
    try:
        ill = parse_illumination(spec)
        if ill.pattern is not None:
            m = pattern_matrix(ill.pattern, module)
            assert m.shape == module.shape and np.isfinite(m).all() and m.min() >= 0 and m.max() <= 1
    except LedsimError as exc:
        one_line(exc)
        return
    assert ill.spec == spec and ill.name and "/" not in ill.name


@fuzz(40)
@given(st.floats(0.05, 10.0), st.sampled_from(["checker", "hlines", "vlines"]))
def test_valid_angle_patterns_are_accepted(size, name):
    """The grammar's positive side: NAME<degrees> with a resolvable size is a pattern."""
    from ledsim.headlight import module_preset, parse_illumination, pattern_matrix

    module = module_preset("nsdd")
    spec = f"{name}{size:.3f}"
    ill = parse_illumination(spec + "+lb")
    assert ill.pattern == spec and ill.lamps
    try:
        m = pattern_matrix(spec, module)
    except LedsimError as exc:       # only a size finer than the module's pixels may be refused
        assert "resolv" in str(exc) or "pixel" in str(exc), exc
        return
    assert set(np.unique(m)) <= {0.0, 1.0}


# -- CLI options ------------------------------------------------------------------------------
def ledsim_args(argv: list[str], opts):
    """``ledsim`` parsed from ``argv`` + the (option, value) pairs, or None once argparse's own
    refusal is checked to be exit 2."""
    from ledsim.cli import build_parser

    for k, v in opts:
        argv = argv + [k, v]
    try:
        return build_parser().parse_args(argv)
    except SystemExit as exc:
        assert exc.code == 2
        return None


opt_values = st.one_of(st.sampled_from(["0", "-1", "nan", "inf", "1e400", "", " ", "3x", "x4", "0x0", "10%",
                                        "abc", "1,2,3,4", "-5%", "2x3x4", "none", "HB", "=", "a=b"]),
                       st.integers(-5, 10 ** 6).map(str), st.text(max_size=8))
RENDER_OPTS = ["--spp", "--seed", "--width", "--height", "--max-depth", "--ambient-lux", "--pattern", "--module",
               "--rig", "-D", "--photometry", "--variant", "--ego-spp", "--window", "--sampler", "--exposure"]


@fuzz(250)
@given(st.lists(st.tuples(st.sampled_from(RENDER_OPTS), opt_values), min_size=1, max_size=3))
@example([("--rig", "\x00")])      # found: ValueError (embedded null byte) from the TOML reader
@example([("--rig", "a\nb")])      # found: a file name's line break made the error two lines
@example([("--ambient-lux", "inf")])   # found: an infinite sky, inf / NaN images
@example([("--ego-spp", "4000000")])   # issue 22: a 2^32-samples RuntimeError after the scene pass
@example([("--spp", "2048"), ("--ego-spp", "1024")])   # 2048 fits 1080p; 1024 x 3 lamps (hb) does not
@example([("--exposure", "nan")])
@example([("--exposure", "1e400")])
@example([("--photometry", "x.ies")])   # a bare FILE: which lamp? one line
def test_render_options(tmp_path_factory, opts):
    """ledsim render's option handling up to (not including) the render: argparse's own exit 2,
    or a one-line LedsimError, or settings that pass every check."""
    from ledsim.render import cli as rcli

    args = ledsim_args(["render", str(REPO / "scenes" / "wall.xml"), "--out", str(tmp_path_factory.mktemp("o") / "x")],
                       opts)
    if args is None:
        return
    got = accepted(rcli._settings_from_args, args)
    if got is None:
        return
    rig, settings_, ills = got
    assert rig.camera.width >= 1 and settings_.spp >= 1 and ills and math.isfinite(settings_.ambient_lux)
    # every pass fits drjit's 32-bit sample index (issue 22: --ego-spp 4000000 rendered, then failed)
    from ledsim.render.ego_pass import lit_lamps

    w = settings_.window
    pixels = w.width * w.height if w is not None else rig.camera.width * rig.camera.height
    most = max(len(lit_lamps(rig, ill)) for ill in ills)
    assert pixels * max(settings_.scene_spp, settings_.lamp_spp(most)) < 2 ** 32
    from ledsim.render.exposure import parse_exposure

    exposure = accepted(parse_exposure, args.exposure)
    assert exposure is None or exposure.auto or 0 < exposure.white_cd_m2 < math.inf


HEADLIGHT_OPTS = ["--photometry", "--pattern", "--module", "--lens"]
lamp_values = st.one_of(opt_values, st.sampled_from(["hd_module=", "hd_module=x.ies", "low_beam_left=x.ies", "x.ies",
                                                     "./a=b.ies", "hd_module==x", "Hd_Module=x"]))


@FAST
@given(st.lists(st.tuples(st.sampled_from(HEADLIGHT_OPTS), lamp_values), min_size=1, max_size=3))
@example([("--photometry", "low_beam_left=x.ies")])   # a lamp the module command does not draw
@example([("--photometry", "hd_module=")])
def test_headlight_photometry_option(opts):
    """ledsim headlight's --photometry (LAMP=FILE or FILE): argparse's exit 2, a one-line
    LedsimError, or the file meant for the HD module."""
    from ledsim.headlight import cli as hcli

    args = ledsim_args(["headlight", "show"], opts)
    if args is None:
        return
    file = accepted(hcli.module_photometry, args.photometry)
    given = [v for k, v in opts if k == "--photometry"]
    if file is not None:
        assert given and given[-1].endswith(file) and file


LD_OPTS = ["--lr", "--weight-decay", "--fraction", "--hb-share", "--epochs", "--batch-size", "--crop", "--size",
           "--max-depth", "--depth-resize", "--loss", "--train-mask", "--roi", "--workers", "--max-steps",
           "--model", "--model-arg", "--preset", "--precision", "--channels-last", "--curve-mask", "--snapshot-epoch",
           "--extra-channel", "--illumination", "--val-illumination", "--no-progress"]
LD_FLAGS = {"--channels-last", "--no-progress"}   # options without a value


@fuzz(250)
@given(st.lists(st.tuples(st.sampled_from(LD_OPTS), opt_values), min_size=1, max_size=3))
@example([("--fraction", "0")])     # found: accepted, failed only once the data was indexed
@example([("--lr", "nan")])         # found: NaN passed 'lr <= 0'
@example([("--precision", "bf16"), ("--preset", "cpu")])
@example([("--precision", "fp16")])
@example([("--curve-mask", "nope")])
@example([("--snapshot-epoch", "0")])
def test_led_depth_train_options(capsys, opts):
    pytest.importorskip("torch")
    from led_depth import cli as lcli

    argv = ["train", "ROOT"]
    for k, v in opts:
        argv += [k] if k in LD_FLAGS else [k, v]
    try:
        args = lcli.build_parser().parse_args(argv)
    except SystemExit as exc:
        assert exc.code == 2
        return
    try:
        cfg = lcli._config(args, argv)
    except SystemExit as exc:
        assert exc.code == 2
        return
    except LedsimError as exc:
        one_line(exc)
        return
    assert cfg.lr > 0 and math.isfinite(cfg.lr) and 0 < cfg.fraction <= 1 and cfg.epochs >= 1
    assert cfg.max_depth > 0 and math.isfinite(cfg.max_depth)
    assert cfg.precision in ("auto", "fp32", "bf16") and isinstance(cfg.channels_last, bool)
    from led_depth.train import TRAIN_MASKS

    assert all(m in TRAIN_MASKS for m in cfg.curve_masks) and all(e >= 1 for e in cfg.snapshot_epochs)
    assert set(cfg.extra_channels) <= {"xy", "reference"}
    assert isinstance(cfg.train_illumination, str) and cfg.progress is not ("--no-progress" in dict(opts))


# -- the dataset layout -----------------------------------------------------------------------
names = st.from_regex(r"[A-Za-z0-9][A-Za-z0-9_.+-]{0,10}", fullmatch=True)


@fuzz(200)
@given(names, st.sampled_from(["train", "val", "test"]), names,
       st.sampled_from(sorted(__import__("ledsim.dataset.layout", fromlist=["MODALITIES"]).MODALITIES)),
       st.integers(0, 10 ** 6))
def test_layout_paths_round_trip_and_are_never_temporary(ill, split, map_name, modality, index):
    from ledsim.dataset import layout

    root = Path("/r")
    p = layout.frame_path(root, ill, split, map_name, modality, index)
    assert layout.rel(root, p) == f"{ill}/{split}/{map_name}/{modality}/{index}{layout.MODALITIES[modality]}"
    assert not layout.is_temp(p.name)                        # a data file is never swept
    assert layout.frame_id(split, map_name, index).split("/") == [split, map_name, str(index)]
    assert not layout.collides_with_root_file(ill) or ill.lower() in {n.lower() for n in layout.ROOT_FILES}


@fuzz(150)
@given(st.integers(0, 10 ** 6), st.sampled_from([".png", ".exr", ".json", ".jsonl"]))
def test_every_atomic_temp_name_is_recognised(tmp_path_factory, index, ext):
    """The names atomic_path and link_or_copy really create are the ones the sweep removes."""
    import tempfile

    from ledsim.dataset import layout

    d = tmp_path_factory.mktemp("tmpnames", numbered=True)
    fd, tmp = tempfile.mkstemp(dir=d, prefix=f".{index}.", suffix=".tmp" + ext)
    __import__("os").close(fd)
    assert layout.is_temp(Path(tmp).name)


@fuzz(150)
@given(st.lists(st.integers(0, 10 ** 5), min_size=1, max_size=30, unique=True))
def test_natural_order_is_numeric(stems):
    from ledsim.dataset import layout

    names_ = [str(s) for s in stems]
    assert sorted(names_, key=layout.natural_key) == [str(s) for s in sorted(stems)]


finite_m = st.floats(-200.0, 200.0, allow_nan=False)
box_extent_m = st.floats(0.2, 20.0, allow_nan=False)


@FAST
@given(st.tuples(finite_m, finite_m, st.floats(0.0, 5.0)), st.tuples(box_extent_m, box_extent_m, box_extent_m),
       st.floats(-math.pi, math.pi), st.sampled_from(["car", "truck", "bus", "person", "rider"]))
def test_glare_target_of_any_xml_box(center, extent, camera_yaw, cls):
    """Any axis-aligned road-user box of a user's XML scene, any camera heading: a heading on the
    box's long axis, a finite eye, and a mirror view exactly for a driver heading away from the ego."""
    from ledsim.road_glare import DRIVER_EYES, from_aabb, glare_target

    lo = np.array(center) - np.array(extent) / 2 * [1, 1, 0]
    hi = lo + extent
    camera, forward = np.array([0.0, 0.0, 1.4]), np.array([math.cos(camera_yaw), math.sin(camera_yaw), 0.0])
    user = from_aabb(f"{cls}.0", cls, lo, hi, camera, forward)
    assert user.size[0] >= user.size[1] and abs(math.sin(2 * user.yaw)) < 1e-9   # along x or y
    target = glare_target(user, camera)
    assert np.isfinite(target.point).all() and np.all(target.eye >= lo - 1e-9) and np.all(target.eye <= hi + 1e-9)
    away = math.cos(user.yaw) * (camera[0] - target.eye[0]) + math.sin(user.yaw) * (camera[1] - target.eye[1]) < 0
    assert target.view == ("mirror" if cls in DRIVER_EYES and away else "direct")


# -- led-depth reproduce config ------------------------------------------------------------------
REPRO_BASE = {
    "name": "fuzz", "dataset": str(REPO / "configs" / "reproduce_cpu_data.toml"), "seeds": [0, 1],
    "domains": ["HB", "Pattern"], "fractions": [0.5], "hb_shares": [0.5], "mix_seeds": [0], "fraction_seeds": [0],
    "train": {"preset": "tiny", "epochs": 1, "workers": 0},
    "eval": {"masks": ["roi", "full"], "bin_size": 10, "batch_size": 8, "workers": 0, "reduction": "pooled"},
    "factors": {"f": {"about": "x", "train": {"extra_channels": ["xy"]}, "Pattern": {"input": {"camera": "log"}},
                      "folders": {"Pattern": "Pattern"}}},
}
REPRO_PATHS = key_paths(REPRO_BASE) + [("eval", "examples"), ("dataset_workers",), ("typo",), ("eval", "typo")] + \
    [("train", k) for k in ("lr", "batch_size", "crop", "size", "max_depth", "loss", "model", "model_kwargs", "roi_box",
                            "cache", "weight_decay", "train_mask", "max_steps", "seed", "curve_masks",
                            "snapshot_epochs", "input", "extra_channels")] + \
    [("factors", "f", k) for k in ("HB", "typo", "train")] + [("factors", "g")]


def toml_text(data: dict) -> str:
    """``data`` as a TOML document (every table inline), for the reader under test."""
    def value(v):
        if isinstance(v, bool):
            return "true" if v else "false"
        if isinstance(v, float):
            return "nan" if math.isnan(v) else ("inf" if v > 0 else "-inf") if math.isinf(v) else repr(v)
        if isinstance(v, int):
            return str(v)
        if isinstance(v, str):
            return json.dumps(v)
        if isinstance(v, list):
            return "[" + ", ".join(value(x) for x in v) + "]"
        return "{" + ", ".join(f"{json.dumps(k)} = {value(x)}" for k, x in v.items()) + "}"
    return "".join(f"{json.dumps(k)} = {value(v)}\n" for k, v in data.items())


def config_or_refusal(tmp_path_factory, capsys, command: str, base: dict, paths, new, load):
    """The mutated config of ``base`` as ``load`` reads it; None once ``led-depth COMMAND`` is
    checked to refuse it with one line, exit 2 and no output folder."""
    from led_depth.cli import main

    folder = tmp_path_factory.mktemp(command, numbered=True)
    path = folder / f"{command}.toml"
    path.write_text(toml_text(mutate(base, paths, new)))
    cfg = accepted(load, path)
    if cfg is None:
        assert main([command, str(path), "--out", str(folder / "out"), "--quiet"]) == 2
        err = capsys.readouterr().err.strip().splitlines()
        assert len(err) == 1 and not (folder / "out").exists(), err
    return cfg


@fuzz(120)
@given(st.lists(st.sampled_from(REPRO_PATHS), min_size=1, max_size=3),
       st.lists(st.one_of(table_values, st.just(_REMOVE)), min_size=3, max_size=3))
@example([("eval", "bin_size")], ["ten", 0, 0])     # issue 22: a traceback once training had started
@example([("eval", "bin_size")], [1e-9, 0, 0])      # issue 22: a hang (1e11 bins)
@example([("eval", "workers")], [-1, 0, 0])         # issue 22: one run trained, then a DataLoader traceback
@example([("seeds",)], [[0, 0], 0, 0])              # issue 22: a study that could never complete
@example([("seeds", 0)], [1.5, 0, 0])               # found: [1.5, 1] became the seeds (1, 1)
@example([("fractions",)], [[0.0], 0, 0])
@example([("train", "batch_size")], [1e300, 0, 0])     # found: passed 'batch_size < 1', then made the dataset
@example([("train", "epochs")], ["x", 0, 0])           # found: TypeError from TrainConfig.check
@example([("train", "model_kwargs")], [{"x": 1}, 0, 0])   # found: accepted, failed when the first run built it
@example([("train", "loss")], [{"foo": 1}, 0, 0])          # found: TypeError from DepthLoss
@example([("factors", "f", "train")], [{"input": 3}, 0, 0])
def test_reproduce_config_is_checked_whole(tmp_path_factory, capsys, paths, new):
    """Any reproduce config is refused with one line (exit 2, nothing written) or is one whose
    every run can start and finish."""
    pytest.importorskip("torch")
    from led_depth.reproduce_config import base_config, eval_options, load_config

    cfg = config_or_refusal(tmp_path_factory, capsys, "reproduce", REPRO_BASE, paths, new, load_config)
    if cfg is None:
        return
    assert len(set(cfg.seeds)) == len(cfg.seeds) >= 2 and all(0 < f < 1 for f in cfg.fractions)
    opts = eval_options(cfg, base_config(cfg, Path(".")), False)
    assert opts.batch_size >= 1 and opts.workers >= 0 and all(math.isfinite(e) for e in opts.bin_edges)
    assert len(opts.bin_edges) <= 10_001
    from led_depth.factors import run_config
    for f in cfg.factors:   # every factor's runs start from a config that checks
        for dom in cfg.domains[:2]:
            run_config(base_config(cfg, Path(".")), f, dom).check()


@FAST
@given(st.one_of(values, st.lists(st.sampled_from(["normals", "semantics", "K", "depth", "", "k"]), max_size=4)),
       st.one_of(st.none(), st.text(max_size=8), st.integers(), st.sampled_from(["HB", "../HB", "/", "."])))
def test_depth_dataset_extras_and_pair(extra, pair_with):
    """DepthDataset(extra=..., pair_with=...): accepted or one LedDepthError line, never another exception."""
    pytest.importorskip("torch")
    from led_depth.data import EXTRAS, DepthDataset
    from led_depth.errors import LedDepthError

    try:
        ds = DepthDataset([], extra=extra, pair_with=pair_with)
    except LedDepthError as exc:
        assert "\n" not in str(exc)
        return
    assert set(ds.extra) <= set(EXTRAS) and (ds.pair_with is None or "/" not in ds.pair_with)


@FAST
@given(st.dictionaries(st.sampled_from(["spp", "seed", "width", "height", "max_depth", "ambient_lux", "window",
                                        "ego_spp", "denoise", "colour", "module"]),
                       st.one_of(st.integers(-3, 5000), st.floats(allow_nan=True), st.sampled_from(
                           ["640:160", "0:0", "x", "", "dmd", "scene-lights", "none"])), max_size=3))
@example({"window": 0})   # found: AttributeError, not one line
def test_render_scene_options(options):
    """ledsim.render_scene's options up to the render: accepted or one LedsimError line (checked by
    render_setup, as ledsim render's are)."""
    from ledsim.api import render_setup_of

    got = accepted(render_setup_of, ["hb"], options)
    if got is not None:
        rig, settings_, ills = got
        assert settings_.spp >= 1 and rig.camera.width >= 1 and ills


# -- led-depth learn-pattern config ------------------------------------------------------------------
LEARN_BASE = {
    "data": str(REPO / "configs" / "study_cpu_data.toml"), "root": "no-such-dataset", "seed": 0, "frames": 4,
    "pattern": {"init": "checker1.0", "budget": "checker1.0", "lr": 0.05, "glare_rules": True},
    "input": {"k_scene": 1.0, "k_ego": 1.0, "camera": "rig"},
    "train": {"preset": "tiny", "epochs": 1, "batch_size": 2, "crop": "none", "size": [36, 64]},
}
LEARN_PATHS = key_paths(LEARN_BASE) + [("typo",), ("pattern", "typo"), ("input", "typo")] + \
    [("train", k) for k in ("lr", "weight_decay", "train_mask", "val_mask", "max_steps", "loss", "model", "input",
                            "workers", "seed", "roi_box", "sky_mask", "curve_masks", "precision")]


@fuzz(120)
@given(st.lists(st.sampled_from(LEARN_PATHS), min_size=1, max_size=3),
       st.lists(st.one_of(table_values, st.just(_REMOVE)), min_size=3, max_size=3))
@example([("input", "camera")], ["log", 0, 0])
@example([("pattern", "lr")], [math.nan, 0, 0])
@example([("train", "val_mask")], ["lit", 0, 0])
def test_learn_pattern_config_is_checked_whole(tmp_path_factory, capsys, paths, new):
    """Any learn-pattern config is refused with one line (exit 2, nothing written) or is one whose
    every value is in range."""
    pytest.importorskip("torch")
    from led_depth.learn_config import TRAIN_MASK_CHOICES, load_learn_config

    cfg = config_or_refusal(tmp_path_factory, capsys, "learn-pattern", LEARN_BASE, paths, new, load_learn_config)
    if cfg is None:
        return
    assert math.isfinite(cfg.lr_pattern) and cfg.lr_pattern > 0 and cfg.seed >= 0
    assert cfg.frames is None or cfg.frames >= 1
    assert cfg.input.camera in ("rig", "sensor") and isinstance(cfg.glare_rules, bool)
    assert cfg.train.train_mask in TRAIN_MASK_CHOICES and cfg.train.val_mask in TRAIN_MASK_CHOICES
    assert cfg.train.epochs >= 1 and cfg.train.batch_size >= 1 and cfg.train.lr > 0


# -- options of this round's commands and benchmarks -------------------------------------------
@FAST
@given(st.lists(st.tuples(st.sampled_from(["--name", "--seed", "--index", "--count"]), opt_values), min_size=1, max_size=3))
@example([("--name", "../x")])      # found: wrote the scene outside --out
@example([("--name", "a/b")])
def test_scene_generate_name_and_counts(opts):
    """``ledsim scene generate``: exit 2, or a --name that is a plain file stem (nothing written
    outside --out)."""
    args = ledsim_args(["scene", "generate", "urban_grid", "--out", "OUT"], opts)
    if args is not None:
        assert args.name and "/" not in args.name and not args.name.startswith(".")


@FAST
@given(st.lists(st.tuples(st.sampled_from(["--frames", "--workers", "--threads", "--spp", "--no-progress",
                                           "--illumination"]), opt_values), min_size=1, max_size=3),
       st.sampled_from(["generate", "export"]))
@example([("--frames", "-1")], "generate")
def test_dataset_command_options(tmp_path_factory, capsys, opts, command):
    """``ledsim dataset generate`` / ``export``: exit 2 (argparse or one line) before anything is
    written, or options in range."""
    from ledsim.cli import main

    out = tmp_path_factory.mktemp("ds", numbered=True) / "out"
    argv = ["dataset", command, str(REPO / "configs" / "default.toml") if command == "generate" else str(out.parent / "none")]
    argv += ["--out", str(out)] + (["--format", "coco"] if command == "export" else [])
    for k, v in opts:
        argv += [k] if k == "--no-progress" else [k, v]
    args = ledsim_args(argv, [])
    if args is None:
        return
    bad = [(k, v) for k, v in opts if k in ("--frames", "--workers", "--threads", "--spp") and
           (not v.strip().lstrip("-").isdigit() or int(v) < (0 if k == "--frames" else 1))]
    if bad or command == "export":   # export of a missing dataset is refused too
        capsys.readouterr()
        assert main(argv) == 2
        err = capsys.readouterr().err.strip().splitlines()
        assert len(err) == 1 and not out.exists(), err


@FAST
@given(st.lists(st.tuples(st.sampled_from(["--illuminations", "--values", "--no-progress"]), opt_values),
                min_size=1, max_size=3))
@example([("--illuminations", "")])   # found: a sweep over no domains was accepted
def test_led_depth_sweep_options(opts):
    """``led-depth sweep``: exit 2, or --illuminations a list of non-empty folder names."""
    pytest.importorskip("torch")
    from led_depth import cli as lcli

    argv = ["sweep", "domain", "ROOT"]
    for k, v in opts:
        argv += [k] if k == "--no-progress" else [k, v]
    try:
        args = lcli.build_parser().parse_args(argv)
    except SystemExit as exc:
        assert exc.code == 2
        return
    assert args.illuminations and all(f and f == f.strip() for f in args.illuminations)


def _bench(name: str):
    import importlib.util

    spec = importlib.util.spec_from_file_location(f"fuzz_{name}", REPO / "benchmarks" / f"{name}.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


BENCH_OPTS = {"bench_glare": ["--map", "--frames", "--size", "--illuminations", "--rounds", "--against", "--child"],
              "bench_setup": ["--installer", "--rounds", "--demo-only", "--quick", "--name"],
              "bench_frame_kernels": ["--map", "--sizes", "--frames", "--spp", "--pattern", "--repeats",
                                      "--structures", "--child", "--shared-only", "--against", "--profile"],
              "bench_frame_setup": ["--map", "--frames", "--first", "--rounds"],
              "bench_share_kernels": ["--map", "--frames"]}
BENCH_FLAGS = {"--demo-only", "--quick", "--shared-only", "--profile"}
bench_values = st.one_of(opt_values, st.sampled_from(["urban_grid", "hb,checker1.0", "checker9", "1,5,7+warm", "8+warm",
                                                      "uv", "setup_x.json", "../x.json", "highway 160 8 1 16 hb 0",
                                                      "-1", "3,6,7", "193c695"]))


@FAST
@given(st.sampled_from(sorted(BENCH_OPTS)), st.data())
@example("bench_frame_kernels", None)
def test_benchmark_options(name, data):
    """A benchmark refuses a bad option with argparse's exit 2 before it measures anything, or
    takes values it can run with (counts >= 1, a known map, illuminations ledsim parses, a plain
    results file name)."""
    from ledsim.headlight import parse_illumination
    from ledsim.scenes import MAP_NAMES

    opts = [] if data is None else data.draw(st.lists(st.tuples(st.sampled_from(BENCH_OPTS[name]), bench_values),
                                                      min_size=1, max_size=3))
    argv = []
    for k, v in opts:
        argv += [k] if k in BENCH_FLAGS else [k, *v.split()] if k == "--child" else [k, v]
    try:
        args = _bench(name).build_parser().parse_args(argv)
    except SystemExit as exc:
        assert exc.code == 2
        return
    for key in ("frames", "size", "rounds", "spp", "repeats"):
        value = getattr(args, key, 1)
        assert value >= 1 if isinstance(value, int) else value
    assert getattr(args, "map", "urban_grid") in MAP_NAMES
    for spec in getattr(args, "illuminations", []) + [getattr(args, "pattern", "hb")]:
        parse_illumination(spec)
    assert all(size >= 1 for size in getattr(args, "sizes", [1]))
    assert getattr(args, "first", 0) >= 0
    if name == "bench_frame_setup":
        assert args.frames and all(i >= 1 for i in args.frames)
    name_ = getattr(args, "name", None)
    assert name_ is None or ("/" not in name_ and name_.endswith(".json"))
    if name == "bench_frame_kernels" and isinstance(args.frames, str):
        head = args.frames.removesuffix("+warm")
        assert all(i.isdigit() for i in head.split(",")) and (("," in head) or not args.frames.endswith("+warm"))

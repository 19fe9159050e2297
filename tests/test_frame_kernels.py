"""Render kernels shared by the frames of a map (render/structure.py) and worker recycling
(dataset/recycling.py, dataset/ray_executor.ActorPool)."""
from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

sys.path.insert(0, str(Path(__file__).resolve().parent))
from ledsim_testing import REPO  # noqa: E402

# two highway frames of one kernel structure (asserted below), another of a different one
SAME_A, SAME_B, OTHER = 1, 5, 0

RENDER_B = """
import json, sys, numpy as np
sys.path.insert(0, {tests!r})
from test_frame_kernels import render_frames
images, missed = render_frames([{b}], share={share})
np.save({out!r}, images[0])
"""


def render_frames(indices, share=True):   # padded by default here: the mechanism under test
    """Each highway frame's dataset pair (64 px window, 4 spp: scene lights denoised, HB and checker
    from one joint ego trace) + z-depth, and how many of each frame's kernels (load included) were
    not in drjit's memory: compiled, or read from its disk cache (which an earlier run may hold)."""
    from ledsim.headlight import parse_illumination
    from ledsim.render import RigLamps, SceneRenderer
    from ledsim.render.renderer import RenderSettings
    from ledsim.render.variant import kernel_counts, kernels_between
    from ledsim.render.window import Window
    from ledsim.rig import Rig
    from ledsim.scenes import generate_frame

    rig = Rig.load("nsdd")
    lamps = RigLamps(rig)
    settings = RenderSettings(spp=4, window=Window.make(640, 64, rig.camera.width, rig.camera.height),
                              ambient_lux=0.5, denoise="scene-lights", share_kernels=share, variant="llvm_ad_rgb")
    specs = {index: generate_frame("highway", 0, index) for index in indices}
    images, missed = [], []
    for index in indices:
        before = kernel_counts()
        r = SceneRenderer(specs[index], rig, settings, lamps=lamps)
        illuminations = [parse_illumination(s) for s in ("hb", "checker1.0")]
        r.plan(illuminations)
        images.append(np.dstack([r.render(ill) for ill in illuminations] + [r.ground_truth().depth_z]))
        k = kernels_between(before, kernel_counts())
        missed.append(k["compiled"] + k["from_disk"])
        del r
    return images, missed


def test_capacity_steps():
    from ledsim.render.structure import capacity

    assert [capacity(n) for n in (0, 8, 9, 16, 17, 33, 64, 65, 700)] == [8, 8, 16, 16, 32, 64, 64, 128, 1024]


def test_padding_fills_the_structure():
    from ledsim.render.structure import kernel_structure, padding
    from ledsim.scenes import generate_frame

    spec = generate_frame("highway", 0, SAME_A)
    s, pad = kernel_structure(spec), padding(spec)
    lit = sum(x.emission is not None for x in spec.shapes)
    assert len(spec.shapes) - lit + pad.shapes == s.shapes and pad.shapes >= 1
    assert lit + pad.area_lights == s.area_lights and pad.area_lights >= 1
    kinds = [lamp.kind for lamp in spec.lamps]
    assert all(kinds.count(k) + n == dict(s.lamps)[k] and n >= 1 for k, n in pad.lamps)
    assert kernel_structure(generate_frame("highway", 0, SAME_B)) == s
    assert kernel_structure(generate_frame("highway", 0, OTHER)) != s


def test_dataset_share_kernels_key():
    from ledsim.dataset.config import parse_config
    from ledsim.errors import LedsimError

    base = {"name": "k", "seed": 1, "frames_per_map": 2, "width": 64, "height": 36, "spp": 2,
            "maps": [{"name": "h", "split": "train", "map": "highway"}]}
    on, off = parse_config(base, REPO), parse_config({**base, "share_kernels": False}, REPO)
    assert on.frame_settings(7).share_kernels and not off.frame_settings(7).share_kernels
    assert on.fingerprint() == off.fingerprint()   # the same images to float rounding: not a new dataset
    with pytest.raises(LedsimError, match="share_kernels must be true or false"):
        parse_config({**base, "share_kernels": "yes"}, REPO)


def _llvm_or_skip():
    from ledsim.render.variant import choose_variant

    try:
        choose_variant("llvm_ad_rgb")
    except Exception:
        pytest.skip("no llvm_ad_rgb here")


@pytest.mark.slow
def test_second_frame_of_a_structure_compiles_nothing_and_renders_as_a_fresh_load(tmp_path):
    """Frame B after frame A (same structure) in one process: no kernel compiled for B - load,
    ground truth, scene lights, ego trace - and B's images are B's own in a fresh process, padded
    or not (float rounding)."""
    _llvm_or_skip()
    images, missed = render_frames([SAME_A, SAME_B])
    assert missed[0] > 0 and missed[1] == 0, missed
    for share in (True, False):
        out = tmp_path / f"b{share}.npy"
        code = RENDER_B.format(tests=str(Path(__file__).parent), b=SAME_B, share=share, out=str(out))
        subprocess.run([sys.executable, "-c", code], check=True, cwd=REPO, timeout=600)
        fresh = np.load(out)
        finite = np.isfinite(fresh)
        assert np.array_equal(finite, np.isfinite(images[1]))
        np.testing.assert_allclose(images[1][finite], fresh[finite], rtol=1e-5, atol=1e-6)
        assert float(images[1][..., :6].mean()) > 0.01   # lit images, not black ones


@pytest.mark.slow   # building the five maps: ~15 s on a loaded machine
def test_procedural_materials_hold_every_material_a_map_draws():
    from ledsim.scenes import generate_frame
    from ledsim.scenes.maps import MAP_NAMES
    from ledsim.scenes.materials import MATERIALS, procedural_materials

    known = procedural_materials()
    assert len(known) == len(set(known)) and set(known) <= set(MATERIALS) and procedural_materials() == known
    for map_name in MAP_NAMES:   # a frame of each (12 of each were checked by hand: none drew more)
        drawn = {s.material for s in generate_frame(map_name, 0, 3).shapes}
        assert drawn <= set(known), (map_name, sorted(drawn - set(known)))


COUNT_ONE_KERNEL = """
import json, sys
sys.path.insert(0, {repo!r})
from ledsim.render.variant import choose_variant, kernel_counts, kernels_between
choose_variant("llvm_ad_rgb")
import drjit as dr, mitsuba as mi
rows = []
for _ in range(2):   # the same kernel twice: the second launch finds it in memory
    before = kernel_counts()
    dr.eval(mi.Float([1.0, 2.0, 3.0]) * 7.25 + dr.opaque(mi.Float, 0.5))
    rows.append(kernels_between(before, kernel_counts()))
print(json.dumps(rows))
"""


def test_kernel_counts_tell_compiled_from_disk_from_memory(tmp_path):
    """One new kernel launched twice in a process with an empty drjit disk cache: compiled, then
    a memory hit; in a second process with that cache: read from disk, then a memory hit."""
    _llvm_or_skip()
    # drjit's disk cache is ~/.drjit; ledsim's variant probe cache stays where it is
    env = dict(os.environ, HOME=str(tmp_path),
               XDG_CACHE_HOME=os.environ.get("XDG_CACHE_HOME", str(Path.home() / ".cache")))
    code = COUNT_ONE_KERNEL.format(repo=str(REPO))
    runs = [json.loads(subprocess.run([sys.executable, "-c", code], check=True, capture_output=True, text=True,
                                      env=env, timeout=300).stdout.splitlines()[-1]) for _ in range(2)]
    one = {"launches": 1, "from_disk": 0, "compiled": 0, "cache_hits": 0}
    assert runs[0] == [{**one, "compiled": 1}, {**one, "cache_hits": 1}], runs
    assert runs[1] == [{**one, "from_disk": 1}, {**one, "cache_hits": 1}], runs


def test_worker_spent_by_frames_or_memory():
    from ledsim.dataset.recycling import worker_spent

    assert not worker_spent(199, 500.0, max_frames=200, budget_mb=1000.0)
    assert worker_spent(200, 500.0, max_frames=200, budget_mb=1000.0)
    assert worker_spent(3, 1000.5, max_frames=200, budget_mb=1000.0)
    assert not worker_spent(3, None, max_frames=200, budget_mb=1000.0)   # RSS unknown: the count alone


class _Ref:
    def __init__(self, value):
        self.value = value


class _FakeRay:
    """ray.wait / get / kill over refs that are already done, in submission order."""

    def __init__(self):
        self.killed = []

    def wait(self, refs, num_returns=1):
        return refs[:num_returns], refs[num_returns:]

    def get(self, ref):
        return [r.value for r in ref] if isinstance(ref, list) else ref.value

    def kill(self, actor):
        self.killed.append(actor)


class _Method:
    def __init__(self, fn):
        self.remote = lambda *a: _Ref(fn(*a))


class _FakeActor:
    def __init__(self, name, rss):
        self.name, self.ran, self.closed = name, [], False
        self.run = _Method(lambda job: self.ran.append(job) or ("ok", {"frame": job, "stats": {"rss_mb": rss(job)}}))
        self.close = _Method(lambda: setattr(self, "closed", True) or True)


def _pool(n, spent, rss=lambda job: 100.0):
    from ledsim.dataset.ray_executor import ActorPool

    made = []
    ray = _FakeRay()
    pool = ActorPool(ray, lambda: made.append(_FakeActor(len(made), rss)) or made[-1], n, spent=spent)
    return pool, ray, made


def test_ray_actors_recycled_by_frame_count():
    pool, ray, made = _pool(1, lambda frames, rss: frames >= 2)
    results = list(pool.results(list(range(5))))
    assert sorted(r[1]["frame"] for r in results) == list(range(5))
    assert [a.ran for a in made] == [[0, 1], [2, 3], [4]]           # 2 frames each, a fresh actor after
    assert ray.killed == made[:2] and all(a.closed for a in made)
    assert pool.recycled == 2


def test_ray_actors_recycled_past_the_memory_budget():
    from ledsim.dataset.recycling import worker_spent

    # frame 1 leaves its actor above the budget: frame 2, queued already, still runs there, then a
    # fresh actor takes the rest (frame 4 is over the budget too, with nothing left to run)
    pool, ray, made = _pool(1, lambda frames, rss: worker_spent(frames, rss, max_frames=100, budget_mb=550.0),
                            rss=lambda job: 700.0 if job in (1, 4) else 400.0)
    results = list(pool.results(list(range(5))))
    assert json.dumps([r[1]["frame"] for r in results]) == "[0, 1, 2, 3, 4]"
    assert [a.ran for a in made] == [[0, 1, 2], [3, 4]] and ray.killed == made[:1] and pool.recycled == 1


def test_summary_says_how_many_frames_compiled_nothing():
    from ledsim.dataset.generate import Summary

    s = Summary("/d", total=4, done_before=0, made=4, frame_s=[1.0] * 4, frames_all_hits=3,
                kernels={"launches": 400, "cache_hits": 380, "from_disk": 4, "compiled": 16})
    assert "kernels per frame: 4.00 compiled, 1.00 from drjit's disk cache, 95.0 cache hits of 100.0 launches; " \
           "3 of 4 frames found every kernel in memory" in s.text()

"""The I/O thread that writes a render's files (``ledsim render``, the dataset worker) runs nothing
of Mitsuba while the next image renders: the writers call no Mitsuba or drjit function, and a
render leaves no Mitsuba object to Python's cyclic garbage collector, which frees what it finds
on whichever thread happens to allocate (the I/O thread too)."""
import gc
import sys
import threading
import types

import pytest

from ledsim_testing import SCENES
from ledsim.render.cli import render_setup, render_to_folder

NATIVE = ("mitsuba", "drjit")


def _native(obj) -> bool:
    return (type(obj).__module__ or "").split(".")[0] in NATIVE


def native_objects_freed_by_gc(garbage) -> list[str]:
    """Mitsuba / drjit objects that collecting ``garbage`` (gc.garbage under DEBUG_SAVEALL) would
    free: held by it, directly or through other objects, but not through a module's globals, a
    class or a frame that is still running."""
    in_garbage = {id(o) for o in garbage}
    globals_ = {id(vars(m)) for m in list(sys.modules.values()) if m is not None and hasattr(m, "__dict__")}
    seen, stack, found = set(), list(garbage), []
    while stack:
        obj = stack.pop()
        if id(obj) in seen or id(obj) in globals_ or isinstance(obj, (types.ModuleType, type)):
            continue
        if isinstance(obj, types.FrameType) and id(obj) not in in_garbage:
            continue
        seen.add(id(obj))
        if _native(obj):
            found.append(type(obj).__qualname__)
            continue
        stack.extend(gc.get_referents(obj))
    return found


class NativeCalls:
    """Records every Mitsuba / drjit function called on the threads named ``ledsim-io*`` that start
    inside the block."""

    def __init__(self):
        self.calls: list[str] = []

    def _profile(self, frame, event, arg):
        if not threading.current_thread().name.startswith("ledsim-io"):
            return
        if event == "c_call":
            owner = getattr(arg, "__self__", None)
            module = getattr(arg, "__module__", None) or (type(owner).__module__ if owner is not None else "")
            if (module or "").split(".")[0] in NATIVE:
                self.calls.append(f"{module}.{arg.__name__}")
        elif event == "call" and (frame.f_globals.get("__name__") or "").split(".")[0] in NATIVE:
            self.calls.append(f"{frame.f_globals['__name__']}.{frame.f_code.co_name}")

    def __enter__(self):
        threading.setprofile(self._profile)
        return self

    def __exit__(self, *exc):
        threading.setprofile(None)


@pytest.fixture
def saved_garbage():
    """gc.garbage of everything the test leaves to the cyclic collector (DEBUG_SAVEALL)."""
    gc.collect()
    gc.garbage.clear()
    gc.set_debug(gc.DEBUG_SAVEALL)
    try:
        yield gc.garbage
    finally:
        gc.set_debug(0)
        gc.garbage.clear()


def test_ledsim_render_io_thread_runs_no_mitsuba(tmp_path, saved_garbage):
    # demo_street: road users, so the glare report traces shadow rays; relight: the capture's integrator
    rig, settings, ills = render_setup(["checker0.5", "checker1.0+mask", "hb"], width=32, height=18, spp=4,
                                      relight=True)
    with NativeCalls() as native:
        record = render_to_folder(SCENES / "demo_street.xml", tmp_path / "out", rig, settings, ills,
                                  log=lambda *a, **k: None)
    assert (tmp_path / "out" / "hb" / "ldr_color.png").is_file() and set(record.images) == {i.spec for i in ills}
    assert native.calls == []
    del record
    gc.collect()
    assert native_objects_freed_by_gc(saved_garbage) == []


def test_dataset_io_thread_runs_no_mitsuba(tmp_path, saved_garbage):
    from ledsim.dataset import FrameWorker, load_config, plan

    cfg = tmp_path / "d.toml"
    cfg.write_text('seed = 3\nframes_per_map = 2\nwidth = 32\nheight = 18\nspp = 1\n'
                   '[[maps]]\nname = "hw"\nsplit = "val"\nmap = "highway"\n')
    config = load_config(cfg)
    with NativeCalls() as native:
        worker = FrameWorker(config, tmp_path / "ds", overlap_io=True)
        try:
            entries = [worker.run(job) for job in plan(config)]
        finally:
            worker.close()
    assert len(entries) == 2 and all(len(e["files"]) > 10 for e in entries)
    assert native.calls == []
    del worker
    gc.collect()
    assert native_objects_freed_by_gc(saved_garbage) == []


def test_the_recorder_sees_a_mitsuba_call_on_the_io_thread():
    """NativeCalls can fail: a Mitsuba call handed to an I/O thread is recorded."""
    from concurrent.futures import ThreadPoolExecutor

    import mitsuba as mi

    from ledsim.render.variant import choose_variant

    choose_variant(None)
    with NativeCalls() as native, ThreadPoolExecutor(1, thread_name_prefix="ledsim-io") as io:
        io.submit(lambda: mi.ScalarTransform4f().translate([1.0, 2.0, 3.0])).result()
    assert native.calls


@pytest.mark.parametrize("fault", ["raise", "ENOSPC"])
def test_a_failed_frame_leaves_no_mitsuba_object_to_the_gc(tmp_path, saved_garbage, monkeypatch, fault):
    """A frame that fails (here while its files are written on the I/O thread) becomes a FrameFailed;
    the failed render's frames, which hold its scene, must not reach the cyclic collector either,
    or the next frame's I/O thread may free that scene while the main thread renders."""
    from ledsim.dataset import FrameWorker, load_config, plan
    from ledsim.dataset.frame import FrameFailed

    cfg = tmp_path / "d.toml"
    cfg.write_text('seed = 3\nframes_per_map = 1\nwidth = 32\nheight = 18\nspp = 1\n'
                   '[[maps]]\nname = "hw"\nsplit = "val"\nmap = "highway"\n')
    config = load_config(cfg)
    monkeypatch.setenv("LEDSIM_DATASET_FAULT", f"val/hw/0={fault}")
    worker = FrameWorker(config, tmp_path / "ds", overlap_io=True)
    try:
        with pytest.raises(FrameFailed):
            worker.run(plan(config)[0])
    finally:
        worker.close()
    del worker
    gc.collect()
    assert native_objects_freed_by_gc(saved_garbage) == []

"""ledsim's imports go one way: each module imports only from its own layer or the ones below it, and
no chain of imports (at module level or inside functions) comes back to where it started.

The layers, bottom to top, follow the data flow of docs/architecture.md: shared leaves (errors, units,
file formats, sampler names), photometry, the HD headlight, the camera model, the scene description,
the rig, glare at road users, the renderer, the dataset, and the command lines and the Python
entry point (`ledsim.api`) on top.
"""
from __future__ import annotations

import ast
import sys
import threading
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
PACKAGE = REPO / "ledsim"

LAYERS = [
    {"errors", "signals", "versions", "spectra", "semantics", "io", "sampling", "data"},
    {"photometry"},
    {"headlight"},
    {"camera"},
    {"scenes"},
    {"rig"},
    {"road_glare"},
    {"render"},
    {"dataset"},
    {"cli", "api", "__init__"},   # the package root re-exports the Python entry point
]
CLI_MODULES = {"cli", "cli_base", "rig_cli", "__main__"}   # besides every package's cli.py

# Circles still to be taken apart (issue 25); the list may only shrink.
KNOWN_CIRCLES: set[frozenset[str]] = set()


def _module(path: Path) -> str:
    parts = path.relative_to(REPO).with_suffix("").parts
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


def _layer(module: str) -> int:
    parts = module.split(".")
    unit = parts[1] if len(parts) > 1 else "__init__"
    if parts[-1] == "cli" or unit in CLI_MODULES:
        unit = "cli"
    return next(i for i, names in enumerate(LAYERS) if unit in names)


def _imports() -> dict[str, dict[str, int]]:
    """module -> {imported ledsim module: first line}, every import statement counted."""
    modules = {_module(p): p for p in PACKAGE.rglob("*.py")}
    graph: dict[str, dict[str, int]] = {}
    for mod, path in modules.items():
        package = mod if path.name == "__init__.py" else mod.rpartition(".")[0]
        out = graph.setdefault(mod, {})
        for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
            if isinstance(node, ast.ImportFrom):
                base = package.split(".")[:len(package.split(".")) - node.level + 1] if node.level else []
                target = ".".join(base + ([node.module] if node.module else []))
                # "from .x import y" imports the module x.y where y is one, else x
                names = [f"{target}.{a.name}" if f"{target}.{a.name}" in modules else target for a in node.names]
            elif isinstance(node, ast.Import):
                names = [a.name for a in node.names]
            else:
                continue
            for n in names:
                if n in modules and n != mod:
                    out.setdefault(n, node.lineno)
    return graph


def test_no_import_climbs_back_up_a_layer():
    back = [f"{mod} (layer {_layer(mod)}) imports {dep} (layer {_layer(dep)}) at line {line}"
            for mod, deps in _imports().items() for dep, line in deps.items() if _layer(dep) > _layer(mod)]
    assert not back, "\n".join(back)


def _circles(graph: dict[str, dict[str, int]]) -> list[list[str]]:
    """Strongly connected components with more than one module (Tarjan)."""
    index, low, stack, on, out = {}, {}, [], set(), []

    def visit(v):
        index[v] = low[v] = len(index)
        stack.append(v)
        on.add(v)
        for w in graph.get(v, {}):
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            comp = []
            while True:
                w = stack.pop()
                on.discard(w)
                comp.append(w)
                if w == v:
                    break
            if len(comp) > 1:
                out.append(sorted(comp))

    for v in sorted(graph):
        if v not in index:
            visit(v)
    return out


def test_no_import_circles():
    circles = [c for c in _circles(_imports()) if frozenset(c) not in KNOWN_CIRCLES]
    assert not circles, "import circles: " + "; ".join(" <-> ".join(c) for c in circles)


def test_the_checks_can_fail():
    """A made-up back-arrow and a made-up circle are found."""
    assert _layer("ledsim.photometry.model") < _layer("ledsim.render.renderer")
    assert _circles({"a": {"b": 1}, "b": {"c": 1}, "c": {"a": 1}, "d": {"a": 1}}) == [["a", "b", "c"]]


# Modules that still import a ledsim module inside a function; the list may only shrink.
KNOWN_INNER_IMPORTS = {
    "ledsim.road_glare",   # being vectorised on another branch
    "ledsim.api",     # the package root's re-export: `import ledsim` must not load the render stack
}
# What may be imported inside a function: heavy, variant-bound or optional (each with its reason
# beside it), or slow third-party imports that a command may never need.
LAZY_OK = {"mitsuba", "drjit", "torch", "ray", "pyoidn", "matplotlib", "colour", "trimesh", "scipy", "PIL"}


def _inner_imports(source: str) -> list[tuple[int, str]]:
    """(line, imported module) of every import statement inside a function, relative ones as '.x'."""
    out = []
    for fn in ast.walk(ast.parse(source)):
        if isinstance(fn, (ast.FunctionDef, ast.AsyncFunctionDef)):
            for node in ast.walk(fn):
                if isinstance(node, ast.ImportFrom):
                    out.append((node.lineno, "." * node.level + (node.module or "")))
                elif isinstance(node, ast.Import):
                    out += [(node.lineno, a.name) for a in node.names]
    return sorted(set(out))


def _misplaced(source: str) -> list[str]:
    return [f"line {line}: {name}" for line, name in _inner_imports(source)
            if name.startswith(".") or name.split(".")[0] not in LAZY_OK]


def test_imports_inside_functions_only_for_heavy_or_optional_dependencies():
    bad = []
    for path in sorted(PACKAGE.rglob("*.py")):
        if _module(path) not in KNOWN_INNER_IMPORTS:
            bad += [f"{path.relative_to(REPO)} {m}" for m in _misplaced(path.read_text(encoding="utf-8"))]
    assert not bad, "move to the module's top:\n" + "\n".join(bad)


def test_the_inner_import_check_can_fail():
    source = ("import json\n\ndef f():\n    from .errors import LedsimError\n    import os\n"
              "    import mitsuba as mi\n    return mi\n")
    assert _misplaced(source) == ["line 4: .errors", "line 5: os"]


def _climbs(calls) -> set[tuple[str, str]]:
    """Of (caller module.function, callee module.function) calls, those from a lower layer to a higher one."""
    def layer(qualified):
        return _layer(qualified.rpartition(".")[0])
    return {(a, b) for a, b in calls if layer(a) < layer(b)}


class _LedsimCalls:
    """Every call from one ledsim function to another, on every thread, while the block runs."""

    def __init__(self):
        self.calls: set[tuple[str, str]] = set()

    def _profile(self, frame, event, _arg):
        caller = frame.f_back
        if event != "call" or caller is None:
            return
        names = [f.f_globals.get("__name__") or "" for f in (caller, frame)]
        if all(n == "ledsim" or n.startswith("ledsim.") for n in names):
            self.calls.add((f"{names[0]}.{caller.f_code.co_name}", f"{names[1]}.{frame.f_code.co_name}"))

    def __enter__(self):
        sys.setprofile(self._profile)
        threading.setprofile(self._profile)
        return self

    def __exit__(self, *exc):
        sys.setprofile(None)
        threading.setprofile(None)


# The climbs one dataset frame makes (issue 25 asked for at most 2): the renderer hands its record
# to the dataset's writer as the ground truth and each image are ready, so the writes overlap the render.
FRAME_CLIMBS = {("ledsim.render.renderer.record", "ledsim.dataset.nsdd_frame.on_ground_truth"),
                ("ledsim.render.renderer.record", "ledsim.dataset.nsdd_frame.on_image")}


def test_a_dataset_frame_climbs_back_up_a_layer_only_through_the_writers_callbacks(tmp_path):
    pytest.importorskip("mitsuba")
    from ledsim.dataset import FrameWorker, load_config, plan

    cfg = tmp_path / "d.toml"
    cfg.write_text('seed = 3\nframes_per_map = 1\nwidth = 32\nheight = 18\nspp = 1\n'
                   '[[maps]]\nname = "hw"\nsplit = "val"\nmap = "highway"\n')   # HB + Pattern, the default
    config = load_config(cfg)
    worker = FrameWorker(config, tmp_path / "ds", overlap_io=True)
    try:
        with _LedsimCalls() as seen:
            entry = worker.run(plan(config)[0])
    finally:
        worker.close()
    assert len(entry["files"]) > 10
    assert len(seen.calls) > 100   # the recorder saw the frame's path
    assert _climbs(seen.calls) == FRAME_CLIMBS


def test_the_climb_count_can_fail():
    assert _climbs({("ledsim.render.renderer.record", "ledsim.dataset.frame.f"),
                    ("ledsim.dataset.frame.f", "ledsim.render.outputs.g")}) == {
        ("ledsim.render.renderer.record", "ledsim.dataset.frame.f")}

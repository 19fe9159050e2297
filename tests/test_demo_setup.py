"""`make demo` installs only the demo's extras: the render path must work without the others."""
import re
import subprocess
import sys
import tomllib
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]


def demo_extras() -> set[str]:
    """The extras in the pip line of the Makefile's step that `make demo` depends on."""
    makefile = (REPO / "Makefile").read_text()
    stamp = re.search(r"^demo: (\S+)", makefile, re.M).group(1)
    recipe = makefile.split(f"\n{stamp}:", 1)[1].split("\n\n", 1)[0]
    return set(re.search(r"pip install .*-e '\.\[([^\]]*)\]'", recipe).group(1).split(","))


def import_names(requirements: list[str]) -> set[str]:
    return {re.match(r"[A-Za-z0-9_.-]+", r).group(0).lower().replace("-", "_") for r in requirements}


def test_make_demo_installs_the_denoiser_its_render_uses_and_not_torch():
    extras = tomllib.loads((REPO / "pyproject.toml").read_text())["project"]["optional-dependencies"]
    demo = demo_extras()
    assert demo == {"denoise"}, demo
    assert "--denoise scene-lights" in re.search(r"^DEMO_ARGS \?= (.+)$", (REPO / "Makefile").read_text(), re.M)[1]
    assert "pyoidn" in import_names(extras["denoise"])
    assert "torch" not in import_names([r for name in demo for r in extras[name]])


def test_the_demo_renders_with_the_other_extras_unimportable(tmp_path):
    """A tiny `make demo` render in a fresh interpreter where torch, ray, pytest, ... cannot be
    imported (a finder first on sys.meta_path refuses them), as in the demo's venv."""
    extras = tomllib.loads((REPO / "pyproject.toml").read_text())["project"]["optional-dependencies"]
    demo = demo_extras()
    blocked = sorted(import_names([r for name, reqs in extras.items() if name not in demo for r in reqs]))
    assert {"torch", "ray", "pytest"} <= set(blocked)
    args = ["render", str(REPO / "scenes" / "demo_street.xml"), "-p", "checker0.5", "-p", "hb", "--width", "48",
            "--height", "27", "--spp", "1", "--ego-spp", "1", "--denoise", "scene-lights", "-q",
            "--out", str(tmp_path / "demo")]
    code = (f"import sys\nclass Absent:\n    def find_spec(self, name, path=None, target=None):\n"
            f"        if name.partition('.')[0] in {blocked!r}: raise ModuleNotFoundError(name)\n"
            f"sys.meta_path.insert(0, Absent())\nfrom ledsim.cli import main\nsys.exit(main({args!r}))")
    run = subprocess.run([sys.executable, "-c", code], cwd=REPO, capture_output=True, text=True, timeout=300)
    assert run.returncode == 0, run.stderr[-2000:]
    assert (tmp_path / "demo" / "preview.png").is_file() and (tmp_path / "demo" / "hb" / "hdr_color.exr").is_file()

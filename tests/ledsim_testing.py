"""Helpers shared by the ledsim tests (paths, tiny rigs)."""
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
SCENES = REPO / "scenes"
PHOTOMETRY = REPO / "photometry"


def write_rig(path: Path, *, width=64, height=36, fov=60.0, hd_photometry="", hd_offset=(0.0, 0.7, -0.5),
              hd_pitch=0.0, lamps=None, preset="nsdd", camera_position=(0.0, 0.0, 1.4)) -> Path:
    lines = [
        "[camera]", f"width = {width}", f"height = {height}", f"fov_h_deg = {fov}",
        f"position = {list(camera_position)}",
        "[hd_module]", f'preset = "{preset}"', f'photometry = "{hd_photometry}"',
        f"offset = {list(hd_offset)}", f"pitch_deg = {hd_pitch}",
    ]
    for name, (file, offset) in (lamps or {}).items():
        lines += [f"[lamps.{name}]", f'photometry = "{file}"', f"offset = {list(offset)}"]
    path.write_text("\n".join(lines) + "\n")
    return path


def fill_mesh_by_traverse(mesh, arrays: dict) -> None:
    """How render/scene.py filled a mesh before ``fill_mesh``: Mitsuba's Python parameter map
    (tests/test_scenes.py checks they agree; benchmarks/bench_frame_setup.py times both)."""
    import mitsuba as mi   # heavy and variant-bound: only where a scene loads

    params = mi.traverse(mesh)
    for name, array in arrays.items():
        params[name] = array
    params.update()

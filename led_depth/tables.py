"""CSV and markdown tables laid out like the paper's: one row per model / domain / region, the
nine metrics as columns in the paper's order (RMSE, Abs Rel, Log10, RMSE Log, SILog, Sq Rel,
δ1, δ2, δ3), the best value of each column in bold."""
from __future__ import annotations

import csv
import math
from pathlib import Path

from .metrics import KEYS, LABELS, LOWER_IS_BETTER

ARROW = {True: "↓", False: "↑"}


def write_csv(path, rows: list[tuple[str, dict]], label: str = "model", extra=()) -> None:
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    with open(path, "w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow([label, *extra, *KEYS])
        for name, m in rows:
            w.writerow([name, *(m.get(e, "") for e in extra), *(f"{m[k]:.6g}" for k in KEYS)])


def markdown(rows: list[tuple[str, dict]], label: str = "Model", bold: bool = True, note: str = "") -> str:
    head = f"| {label} | " + " | ".join(f"{LABELS[k]} {ARROW[LOWER_IS_BETTER[k]]}" for k in KEYS) + " |"
    sep = "|---|" + "---:|" * len(KEYS)
    best = {}
    if bold and len(rows) > 1:
        for k in KEYS:
            vals = [m[k] for _, m in rows if not math.isnan(m[k])]
            if vals:
                best[k] = min(vals) if LOWER_IS_BETTER[k] else max(vals)
    lines = [head, sep]
    for name, m in rows:
        cells = []
        for k in KEYS:
            s = f"{m[k]:.4f}"
            cells.append(f"**{s}**" if k in best and m[k] == best[k] else s)
        lines.append(f"| {name} | " + " | ".join(cells) + " |")
    if note:
        lines += ["", note]
    return "\n".join(lines) + "\n"


def write_markdown(path, rows, label="Model", note="", bold: bool = True) -> None:
    """``bold``: the best value of each column; off where rows do not compete (regions of one model)."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(markdown(rows, label, bold=bold, note=note))

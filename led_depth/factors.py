"""The factor study: one change at a time from a reproduction's baseline, Pattern vs HB per factor.

A reproduce config's ``[factors]`` table names each factor and what it changes::

    [factors.log_luminance]              # both domains: the input encoding
    about = "8-bit sRGB at the rig's fixed white -> log luminance"
    train = {input = {camera = "log"}}
    [factors.module_x3]                  # one domain: the module's light x 3
    Pattern = {input = {k_ego = 3.0}}
    [factors.cell_2deg]                  # one domain on another illumination folder
    folders = {Pattern = "Pattern2"}

``train`` holds [train] keys changed for every domain, a domain's own table those changed for it
alone (over ``train``; an ``input`` table is merged key by key with the baseline's), ``folders`` the
illumination folder a domain trains, validates and tests on instead of its own. A factor trains
``<factor>/<domain>_s<seed>`` for every seed and every domain it changes, each evaluated on its
own folder under its own input; a domain it leaves alone is the baseline's runs. The table then
gives, per factor and region, HB and Pattern (mean, std, n), Pattern vs HB (relative change and
Welch t) and each domain's change from the baseline.
"""
from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field

from .errors import LedDepthError
from .seedstats import compare, mean_std

_KEYS = {"about", "train", "folders"}


@dataclass(frozen=True)
class Factor:
    name: str
    about: str = ""
    train: dict = field(default_factory=dict)       # [train] changes for every domain
    per_domain: dict = field(default_factory=dict)  # domain -> [train] changes for it alone
    folders: dict = field(default_factory=dict)     # domain -> illumination folder

    def changes(self, domain: str) -> bool:
        return bool(self.train or self.per_domain.get(domain) or domain in self.folders)

    def folder(self, domain: str) -> str:
        return self.folders.get(domain, domain)

    def overrides(self, domain: str, base_input: dict | None) -> dict:
        """The TrainConfig fields this factor sets for ``domain``; ``input`` merged over the baseline's."""
        own = self.per_domain.get(domain, {})
        out = {**self.train, **own}
        if isinstance(out.get("input"), dict):   # anything else is left for TrainConfig.check to refuse
            out["input"] = {**(base_input or {}), **{k: v for t in (self.train, own)
                                                     if isinstance(t.get("input"), dict) for k, v in t["input"].items()}}
        return out


def parse_factors(data, domains, folders, where: str) -> tuple[Factor, ...]:
    """The ``[factors]`` table; LedDepthError naming the factor and key at fault.

    ``folders``: the dataset's illumination folders (a factor's ``folders`` must name one of them)."""
    if data is None:
        return ()
    if not isinstance(data, dict):
        raise LedDepthError("[factors] must be a table of factor tables", source=where)
    out = []
    for name, table in data.items():
        if not isinstance(table, dict) or not name or "/" in name:
            raise LedDepthError(f"[factors.{name}] must be a table, named without '/'", source=where)
        unknown = set(table) - _KEYS - set(domains)
        if unknown:
            raise LedDepthError(f"[factors.{name}] unknown key(s) {', '.join(sorted(unknown))} (known: "
                                f"{', '.join(sorted(_KEYS))}, or a domain: {', '.join(domains)})", source=where)
        per_domain = {d: table[d] for d in domains if d in table}
        tables = {"train": table.get("train", {}), "folders": table.get("folders", {}), **per_domain}
        for key, value in tables.items():
            if not isinstance(value, dict):
                raise LedDepthError(f"[factors.{name}].{key} must be a table", source=where)
        bad = {d: f for d, f in tables["folders"].items() if d not in domains or f not in folders}
        if bad:
            raise LedDepthError(f"[factors.{name}].folders maps domains ({', '.join(domains)}) to illumination "
                                f"folders of the dataset ({', '.join(folders)}), not {bad}", source=where)
        about = table.get("about", "")
        if not isinstance(about, str):
            raise LedDepthError(f"[factors.{name}].about must be a string", source=where)
        factor = Factor(name, about, dict(tables["train"]), per_domain, dict(tables["folders"]))
        if not any(factor.changes(d) for d in domains):
            raise LedDepthError(f"[factors.{name}] changes nothing (give train, folders or a domain table)",
                                source=where)
        out.append(factor)
    return tuple(out)


def run_config(base, factor: Factor, domain: str):
    """The baseline TrainConfig with the factor's changes for ``domain``."""
    return dataclasses.replace(base, **factor.overrides(domain, base.input))


# -- the table -------------------------------------------------------------------------------
def side(results: dict, factor: str | None, domain: str, region: str) -> tuple[float, float, int]:
    """RMSE (mean, std, n) over seeds of the in-domain runs of ``domain`` under ``factor`` (None: the
    baseline's), each on the folder it was tested on."""
    rmse = []
    for r in results.values():
        run = r["run"]
        if run.get("factor") != factor or run["illumination"] != domain or run["fraction"] != 1.0 \
                or run["hb_share"] is not None:
            continue
        folder = run.get("folder") or domain
        if folder in r["eval"]:
            rmse.append(r["eval"][folder]["metrics"][region]["rmse"])
    return mean_std(rmse)


def factor_table(results: dict, factors, hb: str, pattern: str, regions) -> dict:
    """Factor -> region -> HB and Pattern RMSE, Pattern vs HB, and each side vs the baseline."""
    table = {}
    for f in (None, *factors):
        name = f.name if f else "baseline"
        rows = {}
        for reg in regions:
            sides = {d: side(results, f.name if f and f.changes(d) else None, d, reg) for d in (hb, pattern)}
            rows[reg] = {"hb": sides[hb], "pattern": sides[pattern], "pattern_vs_hb": compare(sides[pattern], sides[hb])}
            if f:
                rows[reg]["vs_baseline"] = {d: compare(sides[d], side(results, None, d, reg))
                                            for d in (hb, pattern) if f.changes(d)}
        table[name] = {"about": f.about if f else "this config's own HB and Pattern runs", "regions": rows,
                       "changes": [d for d in (hb, pattern) if f is None or f.changes(d)],
                       "train_hours": sum(r["train"]["train_seconds"] for r in results.values()
                                          if r["run"].get("factor") == (f.name if f else None)
                                          and r["run"]["illumination"] in (hb, pattern)
                                          and r["run"]["fraction"] == 1.0 and r["run"]["hb_share"] is None) / 3600}
    return table


def _ms(ms) -> str:
    m, s, n = ms
    return "–" if not n else (f"{m:.2f} ± {s:.2f} ({n})" if n > 1 else f"{m:.2f} (1)")


def _vs(c: dict) -> str:
    if not c:
        return "–"
    t = c["welch_t"]
    return f"{100 * c['relative_change']:+.1f} % ({'one seed' if math.isnan(t) else f't {t:.2f}'})"


def factor_markdown(table: dict, hb: str, pattern: str, labels: dict) -> list[str]:
    lines = ["", "## Factor study (in-domain RMSE, m, mean ± std (seeds); Pattern vs HB: change, Welch t)", "",
             f"| factor | changes | region | {hb} | {pattern} | {pattern} vs {hb} | {hb} vs baseline | "
             f"{pattern} vs baseline |", "|---|---|---|---:|---:|---:|---:|---:|"]
    for name, row in table.items():
        own = [row["regions"][r]["hb" if d == hb else "pattern"][2] for r in row["regions"] for d in row["changes"]]
        if not any(own):
            lines.append(f"| {name} | {', '.join(row['changes'])} | not run yet | | | | | |")
            continue
        for k, (reg, cell) in enumerate(row["regions"].items()):
            vsb = cell.get("vs_baseline", {})
            head = f"| {name} | {', '.join(row['changes'])} " if k == 0 else "| | "
            lines.append(head + f"| {labels.get(reg, reg)} | {_ms(cell['hb'])} | {_ms(cell['pattern'])} | "
                         f"{_vs(cell['pattern_vs_hb'])} | {_vs(vsb.get(hb, {}))} | {_vs(vsb.get(pattern, {}))} |")
    lines += ["", "Training cost (wall hours on this machine, all seeds of the runs a factor trains): "
              + (", ".join(f"{n} {r['train_hours']:.2f}" for n, r in table.items() if r["train_hours"]) or "none yet") + "."]
    lines += ["", "Factors: " + "; ".join(f"**{n}**: {r['about']}" for n, r in table.items() if r["about"]) + "."]
    return lines

"""led-depth reproduce with a baseline and several pattern domains (issue 16: HB vs Pattern vs masked
Pattern): the plan, where each run is evaluated, the every-domain table by hand, and a tiny
three-domain experiment end to end with the road-users masks."""
import dataclasses
import json
import math
from pathlib import Path

import pytest

from led_depth.errors import LedDepthError
from led_depth.metrics import KEYS
from led_depth.reproduce import Run, eval_domains, plan_runs, reproduce
from led_depth.reproduce_config import load_config
from led_depth.reproduce_report import aggregate, cross_pairs, domain_markdown, domain_table
from test_reproduce import DATA as TWO_DOMAIN_DATA   # tests/led_depth is on sys.path (pytest's rootdir-less import)

REPO = Path(__file__).resolve().parents[2]
DOMAINS = ("HB", "Pattern", "Pattern_masked")


def _three_illuminations(data: str) -> str:
    """test_reproduce's tiny dataset plus the masked checker, its test map an oncoming car 8 m ahead (so the
    test split has road users, in the ROI)."""
    road = f'name = "road"\nsplit = "test"\nscene = "{REPO}/scenes/flat_road.xml"\n'
    car = (f'name = "car"\nsplit = "test"\nscene = "{REPO}/scenes/oncoming_car.xml"\n'
           "[maps.params]\ndistance = 8\nlateral = 1.0\n")
    assert road in data and 'Pattern = "checker0.5"\n' in data
    return (data.replace(road, car).replace('name = "tiny-repro"', 'name = "tiny-repro-masked"')
            .replace('Pattern = "checker0.5"\n', 'Pattern = "checker0.5"\nPattern_masked = "checker0.5+mask"\n'))


DATA = _three_illuminations(TWO_DOMAIN_DATA)

REPRO = """
name = "tiny-masked"
dataset = "data.toml"
dataset_workers = 1
seeds = {seeds}
domains = ["HB", "Pattern", "Pattern_masked"]
fractions = {fractions}
hb_shares = {hb_shares}
mix_seeds = [0]
[train]
preset = "tiny"
epochs = 1
size = "none"
workers = 0
[eval]
workers = 0
masks = ["roi", "full", "road_users", "roi_road_users"]
"""


def _configs(folder: Path, seeds="[0, 1]", fractions="[]", hb_shares="[]") -> Path:
    (folder / "data.toml").write_text(DATA)
    (folder / "repro.toml").write_text(REPRO.format(seeds=seeds, fractions=fractions, hb_shares=hb_shares))
    return folder / "repro.toml"


def test_three_domain_plan(tmp_path):
    cfg = load_config(_configs(tmp_path, fractions="[0.5]", hb_shares="[0.5]"))
    runs = plan_runs(cfg)
    assert [r.name for r in runs] == [
        "HB_s0", "Pattern_s0", "Pattern_masked_s0", "HB_s1", "Pattern_s1", "Pattern_masked_s1",
        # data efficiency and the mixed model stay HB vs Pattern
        "HB_50pct_s0", "Pattern_50pct_s0", "HB_50pct_s1", "Pattern_50pct_s1", "mix50pct_s0"]
    where = {r.name: eval_domains(r, cfg.domains) for r in runs}
    assert where["HB_s0"] == list(DOMAINS)
    assert where["Pattern_s0"] == ["HB", "Pattern"]
    assert where["Pattern_masked_s1"] == ["HB", "Pattern_masked"]
    assert where["HB_50pct_s0"] == where["Pattern_50pct_s1"] == where["mix50pct_s0"] == ["HB", "Pattern"]
    assert cross_pairs(cfg.domains) == [("HB", "HB"), ("HB", "Pattern"), ("HB", "Pattern_masked"),
                                        ("Pattern", "HB"), ("Pattern", "Pattern"),
                                        ("Pattern_masked", "HB"), ("Pattern_masked", "Pattern_masked")]


def test_two_domains_evaluate_every_run_on_both():
    for run in (Run("HB_s0", 0, "HB"), Run("Pattern_s0", 0, "Pattern"), Run("mix10pct_s0", 0, None, hb_share=0.1),
                Run("HB_50pct_s0", 0, "HB", fraction=0.5)):
        assert eval_domains(run, ("HB", "Pattern")) == ["HB", "Pattern"]


def test_empty_fractions_and_shares_plan_the_headline_only(tmp_path):
    cfg = load_config(_configs(tmp_path, seeds="[0, 4]"))   # two seeds: the fewest a Welch t compares
    assert cfg.fractions == () and cfg.hb_shares == ()
    assert [r.name for r in plan_runs(cfg)] == ["HB_s0", "Pattern_s0", "Pattern_masked_s0",
                                                "HB_s4", "Pattern_s4", "Pattern_masked_s4"]


@pytest.mark.parametrize("domains", ['["HB", "Pattern", "HB"]', '"HB"', '["HB", ""]'])
def test_bad_domains(tmp_path, domains):
    path = tmp_path / "bad.toml"
    path.write_text(f"dataset = 'd.toml'\ndomains = {domains}\n")
    with pytest.raises(LedDepthError, match="'domains' must be a baseline and one or more pattern"):
        load_config(path)


def _fake_results(values: dict) -> dict:
    """values: (domain, region) -> per-seed RMSE; every metric gets the RMSE, n = 100 pixels per region."""
    results = {}
    for dom in DOMAINS:
        for s in (0, 1):
            run = Run(f"{dom}_s{s}", s, dom)
            metrics = {reg: {**{k: values[(dom, reg)][s] for k in KEYS}, "n": 100 * (1 + i)}
                       for i, reg in enumerate(("roi", "roi_road_users"))}
            results[run.name] = {"run": dataclasses.asdict(run),
                                 "eval": {te: {"metrics": metrics} for te in eval_domains(run, DOMAINS)}}
    return results


def test_domain_table_by_hand():
    values = {("HB", "roi"): (4.0, 6.0), ("Pattern", "roi"): (3.0, 5.0), ("Pattern_masked", "roi"): (5.0, 5.0),
              ("HB", "roi_road_users"): (8.0, 10.0), ("Pattern", "roi_road_users"): (6.0, 8.0),
              ("Pattern_masked", "roi_road_users"): (9.0, 11.0)}
    results = _fake_results(values)
    regions = ["roi", "roi_road_users"]
    table = {f"{tr}->{te}:{reg}": aggregate(results, tr, te, reg) for tr, te in cross_pairs(DOMAINS) for reg in regions}
    dt = domain_table(table, results, DOMAINS, regions)
    rows = dt["rows"]
    assert rows["HB"]["roi"] == (5.0, math.sqrt(2.0), 2) and rows["HB"]["vs"] == {}
    assert rows["Pattern_masked"]["roi_road_users"] == (10.0, math.sqrt(2.0), 2)
    vs_p = rows["Pattern_masked"]["vs"]["Pattern"]
    # Welch: se = sqrt(s1^2/2 + s2^2/2)
    assert vs_p["roi"]["relative_change"] == pytest.approx(0.25) and vs_p["roi"]["welch_t"] == pytest.approx(1.0)
    assert vs_p["roi_road_users"]["relative_change"] == pytest.approx(3 / 7)
    assert vs_p["roi_road_users"]["welch_t"] == pytest.approx(3 / math.sqrt(2.0))
    assert rows["Pattern"]["vs"]["HB"]["roi"]["relative_change"] == pytest.approx(-0.2)
    assert list(rows["Pattern"]["vs"]) == ["HB"]
    assert dt["pixels"] == {"roi": 100, "roi_road_users": 200}
    text = "\n".join(domain_markdown(dt, DOMAINS, {"HB": "hb", "Pattern": "checker1.0",
                                                   "Pattern_masked": "checker1.0+mask"}))
    assert ("| Pattern_masked | checker1.0+mask | 5.000 ± 0.000 | +0.0 % (t = 0.00) | 10.000 ± 1.414 | "
            "+11.1 % (t = 0.71) |") in text
    assert "Pattern_masked vs Pattern: ROI +25.0 % (t = 1.00); ROI road users +42.9 % (t = 2.12)." in text


@pytest.mark.slow
def test_three_domains_end_to_end(tmp_path):
    """Renders 2 + 2 + 2 frames x 3 illuminations at 32x24, trains 6 tiny models (~2 min on 2 busy cores)."""
    cfg = load_config(_configs(tmp_path))
    summary = reproduce(cfg, tmp_path / "out", progress=False, log=lambda m: None)
    assert summary["complete"] and summary["runs_done"] == 6
    rep = tmp_path / "out" / "report"
    text = (rep / "report.md").read_text()
    assert "## Every domain" in text and "| Pattern_masked | checker0.5+mask |" in text
    assert "## Data efficiency" not in text            # no fractions asked for
    assert "| HB→Pattern_masked | ROI road users |" in text
    res = json.loads((rep / "results.json").read_text())
    assert res["domains"]["pixels"]["roi_road_users"] > 0      # the car lies in the ROI
    per_seed = [res["runs"][f"Pattern_masked_s{s}"]["eval"]["Pattern_masked"]["roi_road_users"]["rmse"] for s in (0, 1)]
    assert res["domains"]["rows"]["Pattern_masked"]["roi_road_users"][0] == pytest.approx(sum(per_seed) / 2)
    assert set(res["runs"]["Pattern_s0"]["eval"]) == {"HB", "Pattern"}
    assert (rep / "qualitative.png").is_file()

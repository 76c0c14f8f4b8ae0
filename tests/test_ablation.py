"""The RBPF-HMM ablation table (experiments/results/ablation.md) is what experiments/ablation.py computes from the
committed rows: recomputed here for three rows, line by line, and the figures of two checked against counts
made directly on the rows."""

from __future__ import annotations

import importlib.util
import os
import sys
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]


@pytest.fixture(scope="module")
def ablation():
    spec = importlib.util.spec_from_file_location("ablation", REPO / "experiments" / "ablation.py")
    mod = importlib.util.module_from_spec(spec)
    sys.modules["ablation"] = mod  # its dataclasses look their module up
    spec.loader.exec_module(mod)
    cwd = os.getcwd()
    os.chdir(REPO)
    try:
        yield mod
    finally:
        os.chdir(cwd)


def test_committed_rows_give_the_committed_table(ablation):
    rows = [ablation.ROWS_BY_NAME[n] for n in ("joint", "weight-exact", "skip")]
    recs = ablation.table_rows(rows=rows)
    committed = (REPO / "experiments/results/ablation.md").read_text().splitlines()
    for line in ablation.markdown(recs).splitlines():
        if line.startswith(("| `", "- `")):
            assert line in committed


def test_figures_against_direct_counts(ablation):
    from dyngrid.experiments.execute import read_rows

    joint, exact = ablation.table_rows(rows=[ablation.ROWS_BY_NAME["joint"], ablation.ROWS_BY_NAME["weight-exact"]])
    own = read_rows(REPO / "experiments/results/ablation/joint/tracking/runs.csv")
    rb = [r for r in own if r["method"] == "rbpf-hmm"]
    assert len(rb) == joint["tracking_runs"] == 600
    assert joint["tracking_rate"] == pytest.approx(sum(r["failure"] for r in rb) / 600, abs=1e-12)  # 50 per session
    base = read_rows(REPO / "experiments/results/tracking/runs.csv")
    mcl_s = sum(r["failure"] for r in base if r["method"] == "mcl-s") / 600
    assert joint["tracking_points"] == pytest.approx(mcl_s - joint["tracking_rate"], abs=1e-12)
    assert joint["tracking_points_lo"] < joint["tracking_points"] < joint["tracking_points_hi"]
    # the 15-run subset is paired with the protocol's MCL-S rows of the same sessions and runs
    ex = read_rows(REPO / "experiments/results/ablation/weight-exact/tracking/runs.csv")
    keys = {(r["session"], r["run"]) for r in ex}
    s = [r for r in base if r["method"] == "mcl-s" and (r["session"], r["run"]) in keys]
    assert exact["tracking_runs"] == len(s) == 60
    assert exact["tracking_points"] == pytest.approx((sum(r["failure"] for r in s) - sum(r["failure"] for r in ex)) / 60,
                                                     abs=1e-12)
    assert joint["bench"].endswith("bench_rbpf_joint.json") and exact["bench"] is None


def test_the_committed_protocol_is_the_default():
    """experiments/results/{tracking,global} (the report's tables) were made with RBPF-HMM's defaults: every
    setting their config.json records equals the spec `dyngrid experiment` resolves with no option."""
    import json

    from dyngrid.experiments.plan import resolve_spec, row_settings

    for exp in ("tracking", "global"):
        committed = json.loads((REPO / "experiments/results" / exp / "config.json").read_text())["experiment"]
        default = resolve_spec(exp, {"runs": committed["runs"]}).to_dict()
        for method in committed["methods"]:
            assert row_settings(committed, method, exp) == row_settings(default, method, exp), (exp, method)


def test_update_times_come_from_the_experiments_map(ablation, tmp_path):
    """A bench run on another prior map (``--map``) has the same options as the default's but does not time the
    experiments' setting: the table takes the run on the MCL-S map, whatever the files' order; and each mode's
    time from a run with RBPF-HMM's no-return policy and beams in the weight in that mode (the default: floor
    and 60 beams in tracking, compare and 90 in global runs; a run that records no beams per setting weighed
    180)."""
    import json

    def bench(name, prior, policy, ms, beams=(60, 90), picks=("top-up", "even"), schedule=None):
        doc = {"map": {"prior": prior}, "rbpf": {"weight": "marginal", "dynamic_rule": "changed",
                                                 "max_range_policy": policy},
               "settings": [{"mode": m, "rbpf_update_ms_median": ms * k, "mcl_update_ms_median": 1.0,
                             **({} if b is None else {"weight_beams": b}),
                             **({} if p is None else {"weight_beam_pick": p}),
                             **({} if schedule is None else {"schedule": schedule})}
                            for m, k, b, p in (("tracking", 1, beams[0], picks[0]),
                                               ("global", 10, beams[1], picks[1]))]}
        (tmp_path / name).write_text(json.dumps(doc))

    default = {"weight": "marginal", "dynamic_rule": "changed"}
    bench("bench_rbpf_a_gtmap.json", "/tmp/day/s06_1200.yaml", "floor", 5.0)
    bench("bench_rbpf_b.json", "mcl-s", "floor", 20.0)
    bench("bench_rbpf_c.json", "mcl-s", "compare", 30.0, schedule="spaced")  # recorded or not: spaced
    # the same options on the protocol's scans (--schedule protocol) time another setting: not the table's
    bench("bench_rbpf_a_protocol.json", "mcl-s", "floor", 2.0, schedule="protocol")
    got = ablation.bench_times(default, bench=tmp_path)
    assert (got["tracking_rbpf_ms"], got["global_rbpf_ms"]) == (20.0, 300.0)
    assert got["file"].endswith("bench_rbpf_b.json, " + str(tmp_path / "bench_rbpf_c.json"))
    got = ablation.bench_times(dict(default, rbpf_max_range_policy="compare"), bench=tmp_path)
    assert (got["tracking_rbpf_ms"], got["global_rbpf_ms"]) == (30.0, 300.0)
    assert ablation.bench_times(dict(default, rbpf_weight_beams=180), bench=tmp_path) is None
    bench("bench_rbpf_d.json", "mcl-s", "floor", 40.0, beams=(None, None), picks=(None, None))  # before: 180
    got = ablation.bench_times(dict(default, rbpf_weight_beams=180, rbpf_max_range_policy="floor"), bench=tmp_path)
    assert (got["tracking_rbpf_ms"], got["global_rbpf_ms"]) == (40.0, 400.0)
    (tmp_path / "bench_rbpf_b.json").unlink()
    assert ablation.bench_times(default, bench=tmp_path) is None
    # 60 beams picked evenly (a run that records no pick) time the even pick, not the default's top-up
    bench("bench_rbpf_e.json", "mcl-s", "floor", 50.0, picks=(None, None))
    assert ablation.bench_times(default, bench=tmp_path) is None
    got = ablation.bench_times(dict(default, rbpf_weight_beam_pick="even"), bench=tmp_path)
    assert (got["tracking_rbpf_ms"], got["global_rbpf_ms"]) == (50.0, 300.0)  # global: the compare run

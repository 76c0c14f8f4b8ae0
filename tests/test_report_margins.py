"""RBPF-HMM's paired margins over the baselines in the report (:func:`dyngrid.experiments.report.paired_margin`):
planted outcomes against hand-computed rates, McNemar's exact test against the binomial sum, and the bootstrap
interval against the analytic standard error of a stratified paired difference."""

from __future__ import annotations

import csv
import math

import numpy as np
import pytest

from dyngrid.experiments import paper
from dyngrid.experiments.report import _margins, paired_margin


def _rows(outcomes: dict, mode: str = "tracking") -> list[dict]:
    """Rows of ``{method: array (sessions, runs) of 0/1 failures (tracking) or successes (global)}``."""
    rows = []
    for m, a in outcomes.items():
        for s in range(a.shape[0]):
            for r in range(a.shape[1]):
                v = bool(a[s, r])
                ok = (not v) if mode == "tracking" else v
                rows.append({"session": f"s{s + 1:02d}", "run": r, "method": m, "mode": mode,
                             "success": int(ok), "failure": int(not ok)})
    return rows


def _mcnemar(b: int, c: int) -> float:
    """Exact two-sided McNemar: twice the binomial tail of the smaller discordant count, at most 1."""
    n, k = b + c, min(b, c)
    if n == 0:
        return 1.0
    return min(1.0, 2 * sum(math.comb(n, i) for i in range(k + 1)) / 2 ** n)


def _planted(seed=1, S=3, R=60, pa=0.05, pb=0.3):
    rng = np.random.default_rng(seed)
    fa = (rng.random((S, R)) < pa).astype(int)
    fb = (rng.random((S, R)) < pb).astype(int)
    return fa, fb


def test_tracking_margin_points_ratio_and_mcnemar():
    fa, fb = _planted()
    fb[0, :5] = 1  # some of each kind of discordant pair for sure
    fa[0, :2] = 1
    m = paired_margin(_rows({"rbpf-hmm": fa, "mcl-s": fb}), "rbpf-hmm", "mcl-s", "tracking", n_boot=500)
    ra, rb = fa.mean(axis=1).mean(), fb.mean(axis=1).mean()
    assert m["runs"] == fa.size
    assert m["points"] == pytest.approx(rb - ra, abs=1e-12)
    assert m["ratio"] == pytest.approx(rb / ra, rel=1e-12)
    wins, losses = int(np.sum((fa == 0) & (fb == 1))), int(np.sum((fa == 1) & (fb == 0)))
    assert (m["wins"], m["losses"]) == (wins, losses)
    assert m["p_mcnemar"] == pytest.approx(_mcnemar(wins, losses), rel=1e-9)
    lo, hi = m["ci_points"]
    assert lo <= m["points"] <= hi and m["ci_ratio"][0] <= m["ratio"] <= m["ci_ratio"][1]


def test_bootstrap_interval_matches_the_stratified_standard_error():
    """Resampling runs within sessions, the margin's bootstrap variance is (1/S²) Σ_s var(d_s)/n_s with d the
    per-run difference of the two failures (population variance, as the bootstrap draws); the 95 % interval's
    half-width is then about 1.96 of its root (within 12 % at 4,000 resamples of 3 × 200 runs).  The two
    methods' failures are correlated, so resampling them unpaired would give a wider interval (by 1.7× here)."""
    rng = np.random.default_rng(5)
    fb = (rng.random((3, 200)) < 0.4).astype(int)
    fa = fb * (rng.random(fb.shape) < 0.5)  # it fails mostly where the baseline fails: pairing matters
    m = paired_margin(_rows({"rbpf-hmm": fa, "mcl-s": fb}), "rbpf-hmm", "mcl-s", "tracking", n_boot=4000, seed=3)
    d = (fb - fa).astype(float)
    se = math.sqrt(sum(d[s].var() / d.shape[1] for s in range(d.shape[0])) / d.shape[0] ** 2)
    lo, hi = m["ci_points"]
    assert (hi - lo) / 2 == pytest.approx(1.96 * se, rel=0.12)
    assert (lo + hi) / 2 == pytest.approx(m["points"], abs=0.25 * se)
    again = paired_margin(_rows({"rbpf-hmm": fa, "mcl-s": fb}), "rbpf-hmm", "mcl-s", "tracking", n_boot=4000,
                          seed=3)
    assert again == m  # seeded: the report does not change between rewrites


def test_identical_outcomes_have_no_margin():
    fa, _ = _planted(pa=0.2)
    m = paired_margin(_rows({"rbpf-hmm": fa, "mcl-tm": fa.copy()}), "rbpf-hmm", "mcl-tm", "tracking", n_boot=200)
    assert m["points"] == 0.0 and m["ci_points"] == (0.0, 0.0)
    assert m["ratio"] == 1.0 and (m["wins"], m["losses"], m["p_mcnemar"]) == (0, 0, 1.0)
    no_fail = np.zeros_like(fa)
    m0 = paired_margin(_rows({"rbpf-hmm": no_fail, "mcl-s": fa}), "rbpf-hmm", "mcl-s", "tracking", n_boot=200)
    assert m0["ratio"] == math.inf and m0["ci_ratio"][1] == math.inf  # no failure to divide by


def test_global_margin_is_relative_to_mcl_gt_on_the_runs_all_three_have():
    rng = np.random.default_rng(2)
    S, R = 4, 30
    gt = (rng.random((S, R)) < 0.6).astype(int)
    a = gt * (rng.random((S, R)) < 0.7)
    b = gt * (rng.random((S, R)) < 0.4)
    rows = _rows({"rbpf-hmm": a, "mcl-s": b, "mcl-gt": gt}, mode="global")
    rows = [r for r in rows if not (r["method"] == "mcl-gt" and r["run"] >= 25)]  # MCL-GT has 25 runs only
    m = paired_margin(rows + [dict(rows[0], mode="tracking")], "rbpf-hmm", "mcl-s", "global", n_boot=300)
    k = slice(0, 25)
    g = gt[:, k].mean(axis=1).mean()
    rel_a, rel_b = a[:, k].mean(axis=1).mean() / g, b[:, k].mean(axis=1).mean() / g
    assert m["runs"] == S * 25
    assert m["points"] == pytest.approx(rel_a - rel_b, abs=1e-12)
    assert m["ratio"] == pytest.approx(rel_a / rel_b, rel=1e-12)
    lost_a, lost_b = 1 - a[:, k], 1 - b[:, k]
    assert (m["wins"], m["losses"]) == (int(np.sum((lost_a == 0) & (lost_b == 1))),
                                        int(np.sum((lost_a == 1) & (lost_b == 0))))
    assert paired_margin(rows, "rbpf-hmm", "mcl-tm", "global") is None  # no MCL-TM runs
    one = [r for r in rows if r["run"] == 0]  # one run per session: nothing to resample
    m1 = paired_margin(one, "rbpf-hmm", "mcl-s", "global", n_boot=50)
    assert m1["runs"] == S and m1["ci_points"] == m1["ci_ratio"] == (None, None)


def test_report_section_beside_the_papers_margin(tmp_path):
    fa, fb = _planted()
    md = _margins(tmp_path, _rows({"rbpf-hmm": fa, "mcl-s": fb, "mcl-tm": fb}), "table2", "tracking",
                  ["mcl-s", "mcl-tm"], paper.TABLE2)
    with open(tmp_path / "table2_margins.csv") as fh:
        got = {r["baseline"]: r for r in csv.DictReader(fh)}
    assert float(got["mcl-s"]["paper_points"]) == pytest.approx(0.27 - 0.02)
    assert float(got["mcl-s"]["paper_ratio"]) == pytest.approx(13.5)
    assert float(got["mcl-tm"]["paper_points"]) == pytest.approx(0.05)
    assert float(got["mcl-s"]["points"]) == pytest.approx(fb.mean() - fa.mean())
    assert "| MCL-S | 180 |" in md and "| MCL-TM | 180 |" in md

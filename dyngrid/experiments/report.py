"""Reports in the paper's layout from the ``runs.csv`` files of a results directory.

Written under ``RESULTS/`` (each as Markdown + CSV, figures as PNG), for whichever experiments have rows:

``table1.md/.csv``, ``fig7.png``       global localization: success, Error², σ² per session and on average for
                                       MCL-GT, RBPF-HMM, MCL-S (and MCL-TM when run); success bars (Fig. 7)
``table2.md/.csv``, ``fig9.png``       position tracking: failure, Error², σ² (Table 2); failure bars (Fig. 9)
``fig12.md/.csv``, ``fig12.png``       outlier rejection: failure of Static + Rejection, Static + Robust,
                                       MCL-S, RBPF-HMM per session (Fig. 12)
``fig13.md/.csv``, ``fig13.png``       experience maps: failure over N for both threshold pairs, RBPF-HMM's
                                       failure on the same runs beside them (Fig. 13)
``table1_margins.csv``,                RBPF-HMM's margins over MCL-S and MCL-TM, paired run by run, with
``table2_margins.csv``                 bootstrap intervals and McNemar's test (:func:`paired_margin`), beside
                                       the paper's; in table1.md / table2.md too
``memory.md/.csv``                     RBPF-HMM local maps against an RBPF with one full grid per particle
``slam/slam.md``, ``slam/fig6.png``    SLAM over the whole day and the maps at 9 am / 6 pm (Sec. 6.1; written by
                                       :mod:`dyngrid.experiments.slam`, included when present)
``lifelong*.md/.csv``, ``lifelong.png``  forward in time over several days, when an experiment ran with
                                       ``history="earlier"`` on more than one day (written by
                                       :mod:`.lifelong` before this report, which links it)
``report.md``                          all of the above with the paper's numbers (:mod:`.paper`) beside ours

Aggregation (per session and method): success / failure rate over the runs; Error² and σ² pool the squared
position errors of the *successful* runs (the paper: "the residual squared error in the case the tracking was
successful"), each run contributing its scans (``err_n``, ``err2_mean``, ``err2_var``).  The ``Average`` row
is the mean of the per-session figures (every session weighs the same, as a row of the paper's table).
Success relative to MCL-GT (the paper's convention in Table 1) is ``success / success(MCL-GT)``.
"""

from __future__ import annotations

import csv
import math
from pathlib import Path

import numpy as np

from dyngrid.experiments import paper
from dyngrid.experiments.execute import read_rows
from dyngrid.io.outputs import atomic_open, save_figure, write_text

LABEL = {"mcl-gt": "MCL-GT", "mcl-s": "MCL-S", "mcl-tm": "MCL-TM", "rbpf-hmm": "RBPF-HMM",
         "rbpf-periodic": "RBPF-HMM (time-aware)",
         "static-rejection": "Static + Rejection", "static-robust": "Static + Robust", "experience": "Experience",
         "experience-gt": "Experience (GT maps)"}


# ------------------------------------------------------------------------------------------ aggregation
def pooled(rows) -> tuple[float | None, float | None, int]:
    """Pooled mean and variance of the squared errors of ``rows`` (their ``err_n`` scans each)."""
    n = m1 = m2 = 0.0
    for r in rows:
        k = r.get("err_n") or 0
        if k <= 0 or r.get("err2_mean") is None:
            continue
        mu, var = r["err2_mean"], r.get("err2_var") or 0.0
        n += k
        m1 += k * mu
        m2 += k * (var + mu * mu)
    if n == 0:
        return None, None, 0
    mean = m1 / n
    return mean, max(m2 / n - mean * mean, 0.0), int(n)


def summarize(rows, sessions=None, methods=None, mode: str | None = None) -> dict:
    """``{(session, method): stats}`` with ``runs``, ``success``, ``failure``, ``success_tight``, ``err2``,
    ``var2``, ``conv_time`` (median) and ``update_ms`` (median); plus ``("Average", method)``."""
    if mode is not None:
        rows = [r for r in rows if r["mode"] == mode]
    sessions = sessions or sorted({r["session"] for r in rows})
    methods = methods or sorted({r["method"] for r in rows})
    out = {}
    for m in methods:
        per = []
        for s in sessions:
            rs = [r for r in rows if r["session"] == s and r["method"] == m]
            if not rs:
                continue
            succ = [r for r in rs if r.get("success")]
            e2, v2, _ = pooled(succ)
            ct = [r["convergence_confirmed_s"] for r in rs if r.get("convergence_confirmed_s") is not None]
            st = {"runs": len(rs), "success": len(succ) / len(rs), "failure": 1 - len(succ) / len(rs),
                  "success_tight": float(np.mean([bool(r.get("success_tight")) for r in rs])),
                  "err2": e2, "var2": v2,
                  "conv_time": float(np.median(ct)) if ct else None,
                  "update_ms": float(np.median([r["update_ms_median"] for r in rs
                                                if r.get("update_ms_median") is not None] or [np.nan]))}
            out[(s, m)] = st
            per.append(st)
        if per:
            def avg(k):
                v = [p[k] for p in per if p[k] is not None and not (isinstance(p[k], float) and math.isnan(p[k]))]
                return float(np.mean(v)) if v else None

            out[("Average", m)] = {"runs": sum(p["runs"] for p in per), "success": avg("success"),
                                   "failure": avg("failure"), "success_tight": avg("success_tight"),
                                   "err2": avg("err2"), "var2": avg("var2"), "conv_time": avg("conv_time"),
                                   "update_ms": avg("update_ms")}
    return out


def experience_curve(rows, thresholds: str = "loose", method: str = "experience"
                     ) -> tuple[np.ndarray, np.ndarray, int]:
    """``(N, failure(N), runs)``: the fraction of ``method``'s runs (``experience`` or ``experience-gt``) with
    fewer than N successful localizers (Churchill & Newman's "lost"), N = 1 … number of experiences."""
    col = "exp_ok_loose" if thresholds == "loose" else "exp_ok_tight"
    rs = [r for r in rows if r["method"] == method and r.get(col) is not None]
    if not rs:
        return np.zeros(0, int), np.zeros(0), 0
    e = max(int(r["experiences"]) for r in rs)
    ok = np.array([int(r[col]) for r in rs])
    ns = np.arange(1, e + 1)
    return ns, np.array([float(np.mean(ok < n)) for n in ns]), len(rs)


def _margin(rate, base, mode: str) -> tuple[float, float]:
    """``(points, ratio)`` by which a method with ``rate`` is ahead of a baseline with ``base``: failure rates
    in tracking (the baseline's minus the method's, and their quotient), success rates otherwise (the method's
    minus the baseline's, and their quotient)."""
    hi, lo = (base, rate) if mode == "tracking" else (rate, base)
    return hi - lo, (hi / lo if lo > 0 else math.inf)


def _outcomes(rows, method, key):
    """``{(session, run): 0/1}`` of ``method``'s ``key`` (``"success"`` or ``"failure"``)."""
    return {(r["session"], int(r["run"])): int(bool(r.get(key))) for r in rows if r["method"] == method}


def mcnemar(lost_method, lost_baseline) -> tuple[int, int, float]:
    """``(wins, losses, p)`` of paired runs given as 0/1 lost flags: ``wins`` the runs only the baseline lost,
    ``losses`` those only the method lost, ``p`` the exact two-sided McNemar test of these discordant pairs (a
    binomial test with p = 1/2; 1 when there are none)."""
    from scipy.stats import binomtest

    a, b = np.asarray(lost_method), np.asarray(lost_baseline)
    wins = int(np.sum((a == 0) & (b == 1)))
    losses = int(np.sum((a == 1) & (b == 0)))
    p = binomtest(min(wins, losses), wins + losses, 0.5).pvalue if wins + losses else 1.0
    return wins, losses, float(p)


def paired_margin(rows, method: str, baseline: str, mode: str, n_boot: int = 2000, seed: int = 0) -> dict | None:
    """How far ``method`` is ahead of ``baseline`` on the runs both have, paired run by run (every method of a
    run has the same seed and start).

    Tracking (``mode="tracking"``): ``points`` = failure(baseline) − failure(method) and ``ratio`` =
    failure(baseline) / failure(method).  Global localization: success relative to MCL-GT, as Table 1 reports
    it, ``points`` = rel(method) − rel(baseline) and ``ratio`` = rel(method) / rel(baseline) (runs MCL-GT also
    has).  Rates are the mean of the per-session rates, as the report's ``Average`` row.  ``ci_points`` and
    ``ci_ratio``: 95 % percentile bootstrap intervals, resampling the runs within each session with
    replacement, the same runs for every method (Efron & Tibshirani 1993, ch. 13; ``n_boot`` resamples, seeded
    so the report is reproducible).  ``wins`` / ``losses``: the runs where only the baseline / only the method
    failed; ``p_mcnemar``: the exact two-sided McNemar test of those discordant pairs (a binomial test with
    p = 1/2, :func:`mcnemar`).  None when no run has both methods; the intervals are ``(None, None)`` when a
    session has fewer than two such runs."""
    rows = [r for r in rows if r["mode"] == mode]
    key = "failure" if mode == "tracking" else "success"
    cols = [method, baseline] + ([] if key == "failure" else ["mcl-gt"])
    outs = [_outcomes(rows, m, key) for m in cols]
    runs = sorted(set.intersection(*(set(o) for o in outs)))
    if not runs:
        return None
    x = np.array([[o[k] for o in outs] for k in runs], dtype=float)
    sess = np.array([k[0] for k in runs])
    groups = [np.flatnonzero(sess == s) for s in sorted(set(sess))]

    def stats(idx_groups):
        rate = np.mean([x[i].mean(axis=0) for i in idx_groups], axis=0)  # per-method mean of session rates
        if key == "failure":
            return _margin(rate[0], rate[1], mode)
        if rate[2] == 0:  # no MCL-GT success: no relative rate
            return np.nan, np.nan
        return _margin(rate[0] / rate[2], rate[1] / rate[2], mode)

    pts, ratio = stats(groups)
    rng = np.random.default_rng(seed)
    boot = np.array([stats([i[rng.integers(0, i.size, i.size)] for i in groups]) for _ in range(n_boot)])
    boot = boot[np.isfinite(boot[:, 0])]
    ci_p = ci_r = (None, None)
    if boot.size and min(i.size for i in groups) >= 2:  # a session of one run would not vary at all
        # order statistics, not interpolated: a ratio's upper end may be infinite (no failure left)
        ci_p, ci_r = ((float(np.percentile(v, 2.5, method="lower")), float(np.percentile(v, 97.5, method="higher")))
                      for v in boot.T)
    lost = x[:, :2] if key == "failure" else 1 - x[:, :2]  # the method's and the baseline's lost runs
    wins, losses, p = mcnemar(lost[:, 0], lost[:, 1])
    return {"method": method, "baseline": baseline, "mode": mode, "runs": len(runs), "points": float(pts),
            "ci_points": ci_p, "ratio": float(ratio), "ci_ratio": ci_r, "wins": wins, "losses": losses,
            "p_mcnemar": float(p), "n_boot": n_boot}


# ------------------------------------------------------------------------------------------ formatting
def _pct(v) -> str:
    return "—" if v is None else f"{100 * v:.0f}%"


def _num(v, nd=2) -> str:
    return "—" if v is None else f"{v:.{nd}f}"


def _md_table(header, rows) -> str:
    lines = ["| " + " | ".join(header) + " |", "|" + "|".join("---" for _ in header) + "|"]
    lines += ["| " + " | ".join(str(c) for c in r) + " |" for r in rows]
    return "\n".join(lines) + "\n"


def _write_csv(path, header, rows) -> None:
    with atomic_open(path, "w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(header)
        for r in rows:
            w.writerow(["" if v is None else v for v in r])


def _bars(path, summary, sessions, methods, key, ylabel, title) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    labels = list(sessions) + ["Average"]
    x = np.arange(len(labels))
    w = 0.8 / max(len(methods), 1)
    fig, ax = plt.subplots(figsize=(max(6.0, 0.6 * len(labels) * max(len(methods), 2) / 2), 3.6), dpi=110)
    for j, m in enumerate(methods):
        vals = [summary.get((s, m), {}).get(key) for s in labels]
        ax.bar(x + (j - (len(methods) - 1) / 2) * w, [np.nan if v is None else 100 * v for v in vals], w,
               label=LABEL.get(m, m))
    ax.set_xticks(x)
    ax.set_xticklabels(labels, rotation=45, ha="right", fontsize=8)
    ax.set_ylabel(ylabel)
    ax.set_ylim(0, 105)
    ax.set_title(title, fontsize=10)
    ax.legend(fontsize=8, ncol=min(len(methods), 4))
    fig.tight_layout()
    save_figure(fig, path)
    plt.close(fig)


def _session_order(rows, results: Path):
    import json

    cfgs = sorted(results.glob("*/config.json"))
    for c in cfgs:
        try:
            return [s["name"] for s in json.loads(c.read_text())["day"]["sessions"]]
        except (ValueError, KeyError, TypeError):
            continue
    return sorted({r["session"] for r in rows})


# ------------------------------------------------------------------------------------------ sections
def _table(results, rows, methods, key, title, stem, fig, fig_title, paper_table, mode):
    """Table 1 / Table 2 / Fig. 12 layout; returns the Markdown section."""
    order = [s for s in _session_order(rows, results) if any(r["session"] == s for r in rows)]
    present = [m for m in methods if any(r["method"] == m for r in rows)]
    summ = summarize(rows, order, present, mode=mode)
    gt = "mcl-gt" if "mcl-gt" in present else None
    header = ["Session"]
    for m in present:
        header += [f"{LABEL[m]} {'success' if key == 'success' else 'failure'}", "Error²", "σ²"]
    md_rows, csv_rows = [], []
    csv_header = ["session", "method", "runs", key, "success_rel_gt", "err2", "var2", "success_tight",
                  "conv_time_s", "update_ms", "paper_" + key, "paper_err2", "paper_var2"]
    for i, s in enumerate(order + ["Average"]):
        cells = [s]
        for m in present:
            st = summ.get((s, m))
            if st is None:
                cells += ["—", "—", "—"]
                continue
            rel = None
            if key == "success" and gt is not None and summ.get((s, gt), {}).get("success"):
                rel = st["success"] / summ[(s, gt)]["success"]
            txt = _pct(st[key]) + (f" ({_pct(rel)} rel.)" if rel is not None and m != gt else "")
            cells += [txt, _num(st["err2"]), _num(st["var2"])]
            pkey = "Average" if s == "Average" else f"{i + 1:02d}"
            pv = (paper_table or {}).get(pkey, {}).get(m)
            csv_rows.append([s, m, st["runs"], st[key], rel, st["err2"], st["var2"], st["success_tight"],
                             st["conv_time"], st["update_ms"]] + (list(pv) if pv else [None, None, None]))
        md_rows.append(cells)
    base = results / stem
    _write_csv(base.with_suffix(".csv"), csv_header, csv_rows)
    md = f"### {title}\n\n" + _md_table(header, md_rows)
    if paper_table is not None:
        ph = ["", *[f"{LABEL[m]} {key}" for m in present], *[f"{LABEL[m]} Error²" for m in present]]
        ours = summ
        pr = [["ours"] + [_pct(ours.get(("Average", m), {}).get(key)) for m in present]
              + [_num(ours.get(("Average", m), {}).get("err2")) for m in present],
              ["paper"] + [_pct(paper_table["Average"].get(m, (None,))[0]) for m in present]
              + [_num(paper_table["Average"].get(m, (None, None))[1]) for m in present]]
        g = summ.get(("Average", gt), {}).get("success") if key == "success" and gt else None
        if g:  # the paper's Table 1 is relative to MCL-GT ("used as baseline and thus has a 100% success rate")
            pr.insert(1, ["ours, relative to MCL-GT"]
                      + [_pct(ours.get(("Average", m), {}).get(key, 0.0) / g) for m in present] + [""] * len(present))
        md += "\nAverage, ours beside the paper's:\n\n" + _md_table(ph, pr)
    if paper_table is not None and "rbpf-hmm" in present:
        md += _margins(results, rows, stem, mode, [m for m in ("mcl-s", "mcl-tm") if m in present], paper_table)
    runs = sorted({st["runs"] for (s, m), st in summ.items() if s != "Average"})
    md += f"\nRuns per session and method: {', '.join(map(str, runs))}.\n"
    write_text(base.with_suffix(".md"), md)
    _bars(results / fig, summ, order, present, key, f"{key} rate [%]", fig_title)
    md += f"\n![{fig_title}]({fig})\n"
    return md


def _paper_margin(paper_table, mode, baseline):
    """The paper's ``(points, ratio)`` of RBPF-HMM over ``baseline`` from its ``Average`` row (Table 1 is
    relative to MCL-GT already)."""
    avg = paper_table["Average"]
    if "rbpf-hmm" not in avg or baseline not in avg:
        return None, None
    return _margin(avg["rbpf-hmm"][0], avg[baseline][0], mode)


def _margins(results, rows, stem, mode, baselines, paper_table) -> str:
    """RBPF-HMM's margins over ``baselines`` (:func:`paired_margin`) beside the paper's; writes
    ``<stem>_margins.csv`` and returns the Markdown."""
    def x(v):
        return "∞" if v == math.inf else _num(v, 1)

    what = "failure, points" if mode == "tracking" else "success rel. to MCL-GT, points"
    header = ["over", "runs", what, "95 % interval", "paper", "×", "95 % interval", "paper",
              "only it lost / only RBPF-HMM lost", "McNemar p"]
    md_rows, csv_rows = [], []
    for b in baselines:
        m = paired_margin(rows, "rbpf-hmm", b, mode)
        if m is None:
            continue
        pp, pr = _paper_margin(paper_table, mode, b)
        lo, hi = m["ci_points"]
        ci_p = "—" if lo is None else f"{_num(100 * lo, 1)} – {_num(100 * hi, 1)}"
        ci_r = "—" if lo is None else f"{x(m['ci_ratio'][0])} – {x(m['ci_ratio'][1])}"
        md_rows.append([LABEL[b], m["runs"], _num(100 * m["points"], 1), ci_p,
                        _num(100 * pp, 0) if pp is not None else "—", x(m["ratio"]), ci_r,
                        x(pr) if pr is not None else "—",
                        f"{m['wins']} / {m['losses']}", f"{m['p_mcnemar']:.2g}"])
        csv_rows.append([b, m["runs"], m["points"], lo, hi, pp, m["ratio"], *m["ci_ratio"], pr, m["wins"],
                         m["losses"], m["p_mcnemar"], m["n_boot"]])
    if not md_rows:  # no baseline run beside RBPF-HMM's
        return ""
    _write_csv(results / f"{stem}_margins.csv",
               ["baseline", "runs", "points", "points_lo95", "points_hi95", "paper_points", "ratio", "ratio_lo95",
                "ratio_hi95", "paper_ratio", "baseline_only_lost", "rbpf_hmm_only_lost", "p_mcnemar", "n_boot"],
               csv_rows)
    return ("\nRBPF-HMM's margin, paired run by run (the same seed and start for every method); 95 % bootstrap "
            "intervals from resampling the runs within each session; McNemar's exact test on the runs only one of "
            "the two lost:\n\n" + _md_table(header, md_rows))


def _fig13(results, rows, tracking_rows):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    rb = [r for r in rows if r["method"] == "rbpf-hmm"] or [r for r in tracking_rows if r["method"] == "rbpf-hmm"]
    fig, axes = plt.subplots(2, 1, figsize=(6, 6), dpi=110, sharex=True)
    md = "### Experience maps (Fig. 13)\n\n"
    csv_rows = []
    for ax, thr, name in zip(axes, ("loose", "tight"), ("1 m / 0.5 rad", "0.2 m / 0.1 rad")):
        curves = {m: experience_curve(rows, thr, m) for m in ("experience", "experience-gt")}
        curves = {m: c for m, c in curves.items() if c[2]}
        rb_fail = None
        if rb:
            col = "success" if thr == "loose" else "success_tight"
            rb_fail = 1.0 - float(np.mean([bool(r.get(col)) for r in rb]))
        for m, (ns, fail, n) in curves.items():
            ax.plot(ns, 100 * fail, "o-" if m == "experience" else "s:",
                    label="Experience map" + (" (maps mapped from the logs)" if m == "experience"
                                              else " (ground-truth maps)"))
            ax.set_xticks(ns)
        if rb_fail is not None:
            ax.axhline(100 * rb_fail, color="C3", ls="--", label="RBPF-HMM")
        ax.set_ylabel("failure [%]")
        ax.set_title(f"thresholds {name}", fontsize=10)
        ax.set_ylim(-2, 102)
        if ax.get_legend_handles_labels()[0]:
            ax.legend(fontsize=8)
        ns_all = max((c[0] for c in curves.values()), key=len, default=np.zeros(0, int))
        runs = ", ".join(f"{c[2]} {LABEL.get(m, m)} runs" for m, c in curves.items())
        md += f"Thresholds {name} ({runs or 'no experience runs'}, {len(rb)} RBPF-HMM runs):\n\n"
        table = [[LABEL.get(m, m)] + [_pct(v) for v in fail] + [""] * (len(ns_all) - len(fail)) + [_pct(rb_fail)]
                 for m, (ns, fail, n) in curves.items()]
        md += _md_table(["failure, N ="] + [str(k) for k in ns_all] + ["RBPF-HMM"], table) + "\n"
        for m, (ns, fail, n) in curves.items():
            for k, v in zip(ns, fail):
                csv_rows.append([thr, m, int(k), float(v), n, rb_fail])
    axes[-1].set_xlabel("N (localizers that must succeed)")
    fig.tight_layout()
    save_figure(fig, results / "fig13.png")
    plt.close(fig)
    _write_csv(results / "fig13.csv", ["thresholds", "method", "N", "failure", "runs", "rbpf_hmm_failure"], csv_rows)
    write_text(results / "fig13.md", md)
    return md + "\n![Fig. 13](fig13.png)\n"


def _memory(results, rows, shape):
    rs = [r for r in rows if r.get("local_map_bytes_max") is not None]
    header = ["mode", "particles", "runs", "local map cells (mean)", "cells (max)", "all local maps [MB]",
              "full-grid RBPF [MB]", "peak RSS [MB]", "paper RBPF-HMM [MB]", "paper full-grid [MB]"]
    out = []
    cells = shape[0] * shape[1] if shape else None
    for mode in ("global", "tracking"):
        g = [r for r in rs if r["mode"] == mode]
        if not g:
            continue
        n = int(np.median([r["particles"] for r in g]))
        full = n * cells * 8 / 1e6 if cells else None
        out.append([mode, n, len(g), _num(float(np.mean([r["local_map_cells_mean"] for r in g])), 1),
                    int(max(r["local_map_cells_max"] for r in g)),
                    _num(max(r["local_map_bytes_max"] for r in g) / 1e6, 1), _num(full, 0),
                    _num(float(np.median([r["peak_rss_mb"] for r in g])), 0),
                    _num(paper.MEMORY["rbpf_hmm_bytes"][mode] / 1e6, 0),
                    _num(paper.MEMORY["full_grid_rbpf_bytes"][mode] / 1e6, 0)])
    _write_csv(results / "memory.csv", header, out)
    md = ("### Memory (Sec. 6.2)\n\n" + _md_table(header, out)
          + f"\nFull-grid RBPF: particles × {shape[0] if shape else '?'} × {shape[1] if shape else '?'} cells × "
            "8 bytes (one float64 belief per cell and particle; the paper's map is 369 × 456 cells). "
            "Paper: about 250 cells per local map, mixing time k = 10.\n")
    write_text(results / "memory.md", md)
    return md


def write_report(results) -> Path:
    """Write every table and figure for the experiments found under ``results``; return ``report.md``."""
    results = Path(results)
    rows = {e: read_rows(results / e / "runs.csv") for e in ("global", "tracking", "rejection", "experience",
                                                              "memory")}
    parts = ["# Experiments (Tipaldi, Meyer-Delius & Burgard 2013, Sec. 6)\n",
             "Generated by `dyngrid experiment`; the resolved configuration of each experiment is in "
             "`<experiment>/config.json`, the per-run rows in `<experiment>/runs.csv`.\n"]
    if rows["global"]:
        parts.append(_table(results, rows["global"], ["mcl-gt", "rbpf-hmm", "mcl-s", "mcl-tm"], "success",
                            "Global localization (Table 1)", "table1", "fig7.png", "Global localization: success (Fig. 7)",
                            paper.TABLE1, "global"))
    if rows["tracking"]:
        parts.append(_table(results, rows["tracking"], ["mcl-gt", "rbpf-hmm", "mcl-s", "mcl-tm"], "failure",
                            "Position tracking (Table 2)", "table2", "fig9.png", "Position tracking: failure (Fig. 9)",
                            paper.TABLE2, "tracking"))
    if rows["rejection"]:
        parts.append(_table(results, rows["rejection"], ["static-rejection", "static-robust", "mcl-s", "rbpf-hmm"],
                            "failure", "Outlier rejection (Fig. 12)", "fig12", "fig12.png",
                            "Outlier rejection: failure (Fig. 12)", None, "tracking"))
    if rows["experience"]:
        parts.append(_fig13(results, rows["experience"], rows["tracking"]))
    mem_rows = rows["memory"] + [r for e in ("global", "tracking") for r in rows[e] if r["method"] == "rbpf-hmm"]
    if mem_rows:
        parts.append(_memory(results, mem_rows, _map_shape(results)))
    slam_md = results / "slam" / "slam.md"
    if slam_md.exists():
        text = slam_md.read_text().replace("# SLAM over the whole day", "## SLAM over the whole day", 1)
        parts.append(text + "\n![Fig. 6](slam/fig6.png)\n")
    if (results / "lifelong.md").exists():  # dyngrid.experiments.lifelong, written before this report
        parts.append("## Forward in time over several days\n\nPer day, per time of day and the time-aware "
                     "RBPF-HMM's targets: [lifelong.md](lifelong.md).\n")
    out = results / "report.md"
    write_text(out, "\n".join(parts))
    return out


def _map_shape(results: Path):
    import json

    for c in sorted(results.glob("*/config.json")):
        try:
            mp = json.loads(c.read_text())["day"]["mcl_s_map"]
            if mp:
                from dyngrid.io.mapserver import load_map

                return load_map(mp).shape
        except (ValueError, KeyError, TypeError, OSError):
            continue
    return None

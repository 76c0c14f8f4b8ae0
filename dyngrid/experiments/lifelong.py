"""The report of the lifelong experiments over several days (``--history earlier`` on ``dyngrid simulate …
--days N``): per day, per time of day, the targets of the time-aware RBPF-HMM, and failure against days of
history.

Written under ``RESULTS/`` when a ``tracking`` (or ``global``) experiment there ran with ``history="earlier"``
on sessions of more than one day (:func:`write_lifelong_report`, called by
:func:`dyngrid.experiments.plan.run_experiments` and ``dyngrid experiment report`` before the paper's report,
which links it):

``lifelong.md``            the tables below with the settings and the counts
``lifelong_days.csv``      per method and day: runs, failures (tracking) or successes (global)
``lifelong_hours.csv``     the same per time of day
``lifelong_targets.csv``   the paired comparisons of the time-aware RBPF-HMM (``rbpf-periodic``)
``lifelong.png``           tracking failure against days of history (day d has d − 1 days before it)

Experience maps count as lost for N = 2 (:data:`EXPERIENCE_N`) when fewer than 2 of their localizers succeed
(Fig. 13's rule, :func:`dyngrid.experiments.report.experience_curve`); their runs are the tracking runs of the
other methods (the same seeds and starts), so they are paired with them as the others are.  Paired margins,
intervals and McNemar's test are :func:`dyngrid.experiments.report.paired_margin`'s.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from dyngrid.experiments.execute import read_rows
from dyngrid.io.outputs import save_figure, write_text

#: Experience maps are lost when fewer than this many of their localizers succeed (the issue's N = 2).
EXPERIENCE_N = 2
#: The method name of the experience maps' derived outcome in the tables.
EXPERIENCE_METHOD = f"experience-n{EXPERIENCE_N}"
#: Column order of the tables.
ORDER = ("rbpf-periodic", "rbpf-hmm", "mcl-s", "mcl-tm", EXPERIENCE_METHOD, "mcl-gt")
LABEL = {"rbpf-periodic": "RBPF-HMM time-aware", "rbpf-hmm": "RBPF-HMM homogeneous", "mcl-s": "MCL-S",
         "mcl-tm": "MCL-TM", EXPERIENCE_METHOD: f"Experience maps N = {EXPERIENCE_N}", "mcl-gt": "MCL-GT"}
#: The issue's targets: at most this tracking failure, and at most this fraction of MCL-S's.
MAX_FAILURE = 0.02
MAX_FRACTION_OF_MCL_S = 0.5


def outcome_rows(rows) -> list:
    """``rows`` with each experience-map row (``exp_ok_loose`` set) replaced by a row of method
    :data:`EXPERIENCE_METHOD` whose ``failure`` is "fewer than N localizers succeeded"."""
    out = []
    for r in rows:
        if r["method"] in ("experience", "experience-gt"):
            if r["method"] != "experience" or r.get("exp_ok_loose") is None:
                continue
            lost = int(r["exp_ok_loose"]) < EXPERIENCE_N
            out.append(dict(r, method=EXPERIENCE_METHOD, failure=lost, success=not lost))
        else:
            out.append(r)
    return out


def session_info(results: Path) -> dict:
    """``{session: (day, start_s)}`` from the day record of the experiments' ``config.json``."""
    info = {}
    for c in sorted(Path(results).glob("*/config.json")):
        try:
            for s in json.loads(c.read_text())["day"]["sessions"]:
                info[s["name"]] = (int(s.get("day", 1)), float(s.get("start_s", 0.0)))
        except (OSError, ValueError, KeyError, TypeError):
            continue
    return info


def _hhmm(start_s: float) -> str:
    m = int(round(start_s / 60.0)) % (24 * 60)
    return f"{m // 60:02d}:{m % 60:02d}"


def counts_by(rows, info: dict, key: str, by: str) -> dict:
    """``{(group, method): (k, n)}``: of ``method``'s ``n`` runs in ``group`` (``by="day"``: the session's day;
    ``"hour"``: its time of day, "HH:MM"), ``k`` had ``key`` (``"failure"`` or ``"success"``)."""
    out: dict = {}
    for r in rows:
        if r["session"] not in info:
            continue
        day, start = info[r["session"]]
        g = day if by == "day" else _hhmm(start)
        k, n = out.get((g, r["method"]), (0, 0))
        out[(g, r["method"])] = (k + int(bool(r.get(key))), n + 1)
    return out


def _cell(kn) -> str:
    if kn is None:
        return "–"
    k, n = kn
    return f"{100 * k / n:.1f} % ({k}/{n})"


def _ci(pair, nd=1, scale=100.0) -> str:
    lo, hi = pair
    if lo is None:
        return "no interval"
    f = (lambda v: "∞" if not np.isfinite(v) else f"{scale * v:.{nd}f}")
    return f"{f(lo)} to {f(hi)}"


def _pct1(v) -> str:
    return f"{100 * v:.1f} %"


def _comparison(rows, baseline: str, mode: str) -> dict | None:
    """:func:`~dyngrid.experiments.report.paired_margin` of the time-aware RBPF-HMM against ``baseline``, with
    the baseline's failure rate on the paired runs (``baseline_rate``, the mean of its per-session rates)."""
    from dyngrid.experiments.report import paired_margin

    c = paired_margin(rows, "rbpf-periodic", baseline, mode)
    if c is None:
        return None
    both = {(r["session"], int(r["run"])) for r in rows if r["method"] == "rbpf-periodic"}
    base = [r for r in rows if r["method"] == baseline and (r["session"], int(r["run"])) in both]
    per = {}
    for r in base:
        per.setdefault(r["session"], []).append(bool(r["failure"]))
    c["baseline_rate"] = float(np.mean([np.mean(v) for v in per.values()]))
    return c


def targets(tracking_rows, global_rows) -> dict:
    """The issue's targets, measured: ``failure`` (k, n) of the time-aware RBPF-HMM in tracking, and the paired
    comparisons (:func:`~dyngrid.experiments.report.paired_margin`) with MCL-S, the homogeneous RBPF-HMM and
    experience maps in tracking, with MCL-S in global localization (None where a method has no runs)."""
    tr = [r for r in outcome_rows(tracking_rows) if r["mode"] == "tracking"]
    mine = [r for r in tr if r["method"] == "rbpf-periodic"]
    out = {"failure": (sum(bool(r["failure"]) for r in mine), len(mine)) if mine else None}
    for b in ("mcl-s", "rbpf-hmm", EXPERIENCE_METHOD):
        out[b] = _comparison(tr, b, "tracking")
    gl = [r for r in global_rows if r["mode"] == "global"]
    g = {m: [r for r in gl if r["method"] == m] for m in ("rbpf-periodic", "mcl-s")}
    out["global"] = None
    if g["rbpf-periodic"] and g["mcl-s"]:
        pairs = {(r["session"], int(r["run"])): r for r in g["mcl-s"]}
        both = [(r, pairs[(r["session"], int(r["run"]))]) for r in g["rbpf-periodic"]
                if (r["session"], int(r["run"])) in pairs]
        if both:
            from dyngrid.experiments.report import mcnemar

            a = sum(bool(x["success"]) for x, _ in both)
            b = sum(bool(y["success"]) for _, y in both)
            wins, losses, p = mcnemar([not x["success"] for x, _ in both], [not y["success"] for _, y in both])
            out["global"] = {"runs": len(both), "success": a, "baseline_success": b, "wins": wins,
                             "losses": losses, "p_mcnemar": p}
    return out


def _verdict_ahead(c) -> str:
    if c is None:
        return "not measured"
    lo = c["ci_points"][0]
    if c["points"] > 0 and lo is not None and lo > 0:
        return "met (interval above 0)"
    if c["points"] > 0:
        return "not shown (ahead, interval includes 0)"
    return "not met"


def _target_table(t: dict) -> tuple[list, list, list]:
    """Header, rows (measured, target, verdict) and CSV rows of the targets."""
    header = ["", "time-aware RBPF-HMM tracking failure", "vs MCL-S (tracking)", "vs homogeneous RBPF-HMM",
              f"vs experience maps N = {EXPERIENCE_N}", "global success vs MCL-S"]
    measured, target, verdict, csv_rows = ["measured"], ["target"], ["verdict"], []
    f = t["failure"]
    measured.append(_cell(f) if f else "–")
    target.append(f"≤ {100 * MAX_FAILURE:.0f} %")
    verdict.append("not measured" if f is None else ("met" if f[0] <= MAX_FAILURE * f[1] else "not met"))
    for b in ("mcl-s", "rbpf-hmm", EXPERIENCE_METHOD):
        c = t[b]
        if c is None:
            measured.append("–")
        else:
            measured.append(f"{LABEL[b]} {_pct1(c['baseline_rate'])}; time-aware ahead by "
                            f"{100 * c['points']:.1f} points ({_ci(c['ci_points'])}), ratio {c['ratio']:.2f} "
                            f"({_ci(c['ci_ratio'], 2, 1.0)}); lost by {LABEL[b]} only: {c['wins']} runs, by the "
                            f"time-aware only: {c['losses']}; McNemar p = {c['p_mcnemar']:.3g}; "
                            f"{c['runs']} paired runs")
            csv_rows.append(["tracking", b, c["runs"], c["points"], *c["ci_points"], c["ratio"], *c["ci_ratio"],
                             c["wins"], c["losses"], c["p_mcnemar"]])
        if b == "mcl-s":
            target.append(f"failure ≤ {MAX_FRACTION_OF_MCL_S:g} × MCL-S's (ratio ≥ {1 / MAX_FRACTION_OF_MCL_S:g})")
            if c is None:
                verdict.append("not measured")
            else:
                lo = c["ci_ratio"][0]
                ok = c["ratio"] >= 1 / MAX_FRACTION_OF_MCL_S
                verdict.append(("met" if lo is not None and lo >= 1 / MAX_FRACTION_OF_MCL_S else
                                "point estimate met, interval reaches below") if ok else "not met")
        else:
            target.append("ahead, paired")
            verdict.append(_verdict_ahead(c))
    g = t["global"]
    if g is None:
        measured.append("–")
        verdict.append("not measured")
    else:
        measured.append(f"{g['success']}/{g['runs']} against MCL-S {g['baseline_success']}/{g['runs']}; "
                        f"{g['wins']} runs only time-aware succeeded, {g['losses']} only MCL-S; McNemar p = "
                        f"{g['p_mcnemar']:.3g}")
        verdict.append("met" if g["success"] > g["baseline_success"] else "not met")
        csv_rows.append(["global", "mcl-s", g["runs"], (g["success"] - g["baseline_success"]) / g["runs"], "", "",
                         "", "", "", g["wins"], g["losses"], g["p_mcnemar"]])
    target.append("ahead")
    return header, [measured, target, verdict], csv_rows


def _group_table(counts, groups, methods, first):
    header = [first] + [LABEL.get(m, m) for m in methods]
    rows = [[g] + [_cell(counts.get((g, m))) for m in methods] for g in groups]
    csv_rows = [[g, m, *counts[(g, m)]] for g in groups for m in methods if (g, m) in counts]
    return header, rows, csv_rows


def _figure(path, counts, days, methods) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(6.4, 3.8), dpi=110)
    for m in methods:
        xs = [d - 1 for d in days if (d, m) in counts]
        ys = [100 * counts[(d, m)][0] / counts[(d, m)][1] for d in days if (d, m) in counts]
        if xs:
            ax.plot(xs, ys, marker="o", label=LABEL.get(m, m))
    ax.set_xlabel("days of history before the session")
    ns = sorted({counts[(d, m)][1] for d in days for m in methods if (d, m) in counts})
    runs = f"{ns[0]} runs" if len(ns) == 1 else f"{ns[0]}–{ns[-1]} runs"
    ax.set_ylabel(f"tracking failure [%] ({runs} per point)")
    ax.set_xticks([d - 1 for d in days])
    ax.set_ylim(bottom=0)
    ax.set_title("Position tracking forward in time: failure against days of history", fontsize=10)
    ax.legend(fontsize=8)
    fig.tight_layout()
    save_figure(fig, path)
    plt.close(fig)


def write_lifelong_report(results) -> Path | None:
    """Write the lifelong report files (module docstring) under ``results``; ``lifelong.md``'s path, or None
    when no tracking or global experiment there ran with ``history="earlier"`` on more than one day."""
    from dyngrid.experiments.report import _md_table, _write_csv

    results = Path(results)
    info = session_info(results)
    rows, cfgs = {}, {}
    for e in ("tracking", "global"):
        try:
            cfgs[e] = json.loads((results / e / "config.json").read_text())
        except (OSError, ValueError):
            continue
        if cfgs[e].get("experiment", {}).get("history") != "earlier":
            continue
        rows[e] = read_rows(results / e / "runs.csv")
    rows = {e: r for e, r in rows.items() if r}
    days_run = {info[r["session"]][0] for rs in rows.values() for r in rs if r["session"] in info}
    if not rows or len(days_run) < 2:
        return None
    parts = ["# Forward in time over several days\n",
             "Every method of a session uses only what was recorded before it (earlier days and the earlier "
             "sessions of the same day); generated by `dyngrid experiment … --history earlier`, the settings and "
             "commands in `<experiment>/config.json`, the rows in `<experiment>/runs.csv`.\n"]
    for e, rs in rows.items():
        cmd = (cfgs[e].get("commands") or [{}])
        spec = cfgs[e]["experiment"]
        sessions = sorted({r["session"] for r in rs})
        methods = sorted({r["method"] for r in rs})
        parts.append(f"## {e}: {len(rs)} rows, {len(sessions)} sessions, {len(methods)} methods\n")
        parts.append(f"Runs per session {spec['runs']} (rows so far: {len(rs) // max(len(methods), 1)} per method), "
                     f"{spec['particles_' + ('global' if e == 'global' else 'tracking')]} particles, beams "
                     f"{spec['beams'] or 'all'}, RBPF-HMM prior {spec['prior']}, rates by {spec['learn_method']}, "
                     f"experiences {spec.get('experience_sessions', 'all')}.  Commands:\n")
        parts += [f"    {' '.join(c['command'])}" for c in cmd if c.get("command")]
        parts.append("")
    t = targets(rows.get("tracking", []), rows.get("global", []))
    header, trows, tcsv = _target_table(t)
    parts.append("## The targets (time-aware RBPF-HMM, days of the rows)\n")
    parts.append("Margins are the baseline's failure minus the time-aware RBPF-HMM's (points) and their quotient "
                 "(ratio), means of the per-session rates, with 95 % bootstrap intervals over the runs of each "
                 "session, paired run by run.\n")
    parts.append(_md_table(header, trows))
    _write_csv(results / "lifelong_targets.csv",
               ["mode", "baseline", "runs", "points", "points_lo", "points_hi", "ratio", "ratio_lo", "ratio_hi",
                "baseline_only_lost", "time_aware_only_lost", "p_mcnemar"], tcsv)
    day_csv, hour_csv = [], []
    for e, rs in rows.items():
        key = "failure" if e == "tracking" else "success"
        rs = outcome_rows(rs)
        methods = [m for m in ORDER if any(r["method"] == m for r in rs)]
        by_day = counts_by(rs, info, key, "day")
        by_hour = counts_by(rs, info, key, "hour")
        days = sorted({g for g, _ in by_day})
        hours = sorted({g for g, _ in by_hour})
        h, body, c = _group_table(by_day, days, methods, "day")
        parts.append(f"## {e}: {key} per day\n")
        parts.append(_md_table(h, body))
        day_csv += [[e, key, *x] for x in c]
        h, body, c = _group_table(by_hour, hours, methods, "time of day")
        parts.append(f"## {e}: {key} per time of day (days {days[0]}–{days[-1]})\n")
        parts.append(_md_table(h, body))
        hour_csv += [[e, key, *x] for x in c]
        if e == "tracking":
            _figure(results / "lifelong.png", by_day, days, methods)
            parts.append("![tracking failure against days of history](lifelong.png)\n")
    _write_csv(results / "lifelong_days.csv", ["experiment", "outcome", "day", "method", "count", "runs"], day_csv)
    _write_csv(results / "lifelong_hours.csv", ["experiment", "outcome", "time_of_day", "method", "count", "runs"],
               hour_csv)
    out = results / "lifelong.md"
    write_text(out, "\n".join(parts))
    return out


__all__ = ["EXPERIENCE_N", "EXPERIENCE_METHOD", "counts_by", "outcome_rows", "session_info", "targets",
           "write_lifelong_report"]

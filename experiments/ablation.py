"""The RBPF-HMM ablation: one row per RBPF-HMM option set, tracking and global localization against MCL-S.

Each row is a set of ``dyngrid experiment`` options (:data:`ROWS`).  Its rows live in
``experiments/results/ablation/<row>/<experiment>/runs.csv`` (the protocol's own, ``protocol``, in
``experiments/results/<experiment>/``); the MCL-GT and MCL-S rows a row's directory does not hold are those of
its ``baseline`` row (the same seeds and starts), used only where every setting that decides an MCL row is the
same in both ``config.json`` (:func:`dyngrid.experiments.plan.row_settings`).

Per row and experiment the table gives RBPF-HMM's failure (tracking) or success relative to MCL-GT (global) as
the report's ``Average`` row does (the mean of the per-session rates), and its margin over MCL-S paired run by
run with the report's 95 % bootstrap intervals (:func:`dyngrid.experiments.report.paired_margin`), on the runs
both methods have; and Fig. 13's comparison on the experience runs (:func:`fig13`).  The update time is that
of the committed ``benchmarks/results/bench_rbpf*.json`` run with the row's weight, dynamic-cell rule, static
cells, no-return policy and weight beams on the experiments' MCL-S map (``python benchmarks/bench_rbpf.py`` with
those options), where there is one.

Usage::

    python experiments/ablation.py                       # experiments/results/ablation.md and .csv from the rows
    python experiments/ablation.py --commands            # the dyngrid commands that write every row's rows
    python experiments/ablation.py --run joint --data /tmp/dyngrid-day [--workers 2]

``--run ROW`` runs the row's ``dyngrid experiment`` commands (finished runs are kept; the baseline rows are
copied with ``--reuse-from``; ``<dir>/cache`` is linked to ``experiments/results/cache``), then rewrites the
table.  A new option set is a new entry of :data:`ROWS`.
"""

from __future__ import annotations

import argparse
import csv
import json
import math
import os
import subprocess
import sys
from dataclasses import dataclass, field
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
RESULTS = Path("experiments/results")
BENCH = Path("benchmarks/results")
DAY = "/tmp/dyngrid-day"
#: Runs per session of the experience experiment (Fig. 13): the first tracking runs of each session.
EXPERIENCE_RUNS = 15


@dataclass(frozen=True)
class Row:
    """One RBPF-HMM option set: its ``dyngrid experiment`` options, runs per session of each experiment, the
    row whose MCL rows it is paired with, the rows its commands copy finished runs from (``--reuse-from``;
    None: the baseline), and (for a subset) its sessions and methods."""

    name: str
    label: str
    options: tuple = ()
    runs: dict = field(default_factory=lambda: {"tracking": 50, "global": 10})
    baseline: str = "paper"
    reuse: tuple | None = None
    sessions: tuple = ()
    methods: tuple = ()

    def dir(self, results: Path = RESULTS) -> Path:
        return results if self.name == "protocol" else results / "ablation" / self.name

    def commands(self, data: str = DAY, results: Path = RESULTS, workers: int = 2) -> list[list[str]]:
        out = []
        for exp, runs in self.runs.items():
            cmd = ["dyngrid", "experiment", exp, "--data", data, "--out", str(self.dir(results)),
                   "--runs", str(runs), "--workers", str(workers), *self.options]
            if self.sessions:
                cmd += ["--sessions", ",".join(self.sessions)]
            if self.methods:
                cmd += ["--methods", ",".join(self.methods)]
            reuse = (self.baseline,) if self.reuse is None else self.reuse
            if reuse:
                cmd += ["--reuse-from", ",".join(str(ROWS_BY_NAME[r].dir(results)) for r in reuse)]
            if self.name != "protocol":
                cmd.append("--no-report")
            out.append(cmd)
        return out


SMOOTHED = ("--rbpf-prior", "smoothed", "--rbpf-dynamic", "changed")
#: the paper's weight and dynamic cells, from the learned stationary occupancy
PAPER = ("--rbpf-weight", "bz", "--rbpf-dynamic", "flip")
#: RBPF-HMM's no-return readings compared in every run (the rows measured so) or skipped in every run
COMPARE = ("--rbpf-max-range", "compare")
SKIP = ("--max-range", "skip", "--rbpf-max-range", "skip")
#: every beam of the simulated laser in RBPF-HMM's weight (the rows measured so; the default weighs 60)
ALL180 = ("--rbpf-weight-beams", "180")
#: the weight's beams evenly spread in every run (the default tops them up with returned readings in tracking)
EVEN = ("--rbpf-weight-beam-pick", "even")
FOUR = ("s01_0700", "s04_1000", "s08_1400", "s11_1700")
ROWS = [
    Row("protocol", "the default: smoothed start, changed cells, marginal weight; 60 beams in it topped up "
        "with returned readings and no-return readings floored in tracking, 90 evenly spread beams and the "
        "readings compared in global runs",
        reuse=("paper", "default", "weight-beams-90")),
    Row("default", "the default: 60 beams topped up with returned readings in tracking, 90 evenly spread in "
        "global runs (its runs are the protocol's; the global ones those of weight-beams-90)", (),
        reuse=("weight-beams-90",), methods=("rbpf-hmm",)),
    Row("even-beams", "the default with the 60 beams of the weight evenly spread in tracking too",
        EVEN, {"tracking": 50}, reuse=(), methods=("rbpf-hmm",)),
    Row("floor", "the default with all 180 beams in the weight (no-return readings floored)",
        ("--rbpf-max-range", "floor") + ALL180, {"tracking": 50}, reuse=(), methods=("rbpf-hmm",)),
    Row("compare", "all 180 beams in the weight, no-return readings compared in tracking too", COMPARE + ALL180,
        reuse=(), methods=("rbpf-hmm",)),
    Row("paper", "BZ weight, flipping cells, stationary start (the paper's weight and cells)",
        PAPER + ("--rbpf-prior", "stationary") + COMPARE + ALL180, reuse=()),
    Row("weight-marginal", "marginal weight, flipping cells, stationary start",
        ("--rbpf-weight", "marginal", "--rbpf-dynamic", "flip", "--rbpf-prior", "stationary") + COMPARE + ALL180,
        {"tracking": 15}, sessions=FOUR, methods=("rbpf-hmm",)),
    Row("weight-exact", "exact weight, flipping cells, stationary start",
        ("--rbpf-weight", "exact", "--rbpf-dynamic", "flip", "--rbpf-prior", "stationary") + COMPARE + ALL180,
        {"tracking": 15}, sessions=FOUR, methods=("rbpf-hmm",)),
    Row("prior-map", "BZ, flipping cells, start m0 = the MCL-S map (the paper's)",
        PAPER + ("--rbpf-prior", "map") + COMPARE + ALL180, {"tracking": 15}, sessions=FOUR, methods=("rbpf-hmm",)),
    Row("weight-beams-90", "the compare row with 90 of the 180 beams in the weight, evenly spread (its global "
        "runs are the default's)",
        ("--rbpf-weight-beams", "90") + EVEN + COMPARE, reuse=("paper",)),
    Row("objects", "smoothed, objects weight, learned static cells",
        SMOOTHED + ("--rbpf-weight", "objects", "--rbpf-static", "learned") + COMPARE + ALL180,
        {"tracking": 50, "global": 7}),
    Row("place", "smoothed, objects weight, static cells of the empty place",
        SMOOTHED + ("--rbpf-weight", "objects", "--rbpf-static", "place") + COMPARE + ALL180),
    Row("joint", "the place set with the joint weight",
        SMOOTHED + ("--rbpf-weight", "joint", "--rbpf-static", "place") + COMPARE + ALL180),
    Row("joint-clip", "the joint set, start beliefs in [0.25, 0.75]",
        SMOOTHED + ("--rbpf-weight", "joint", "--rbpf-static", "place", "--rbpf-prior-clip", "0.25") + COMPARE
        + ALL180,
        {"tracking": 50}),
    Row("skip", "the place set, no-return readings skipped by every method in every run",
        SMOOTHED + ("--rbpf-weight", "objects", "--rbpf-static", "place") + SKIP + ALL180,
        {"tracking": 50, "global": 1}, baseline="skip", reuse=()),
    Row("joint-skip", "the joint set, no-return readings skipped by every method",
        SMOOTHED + ("--rbpf-weight", "joint", "--rbpf-static", "place") + SKIP + ALL180, {"tracking": 50},
        baseline="skip"),
    Row("bz-skip", "the place set with the BZ weight, no-return readings skipped by every method",
        SMOOTHED + ("--rbpf-weight", "bz", "--rbpf-static", "place") + SKIP + ALL180, {"tracking": 50},
        baseline="skip"),
    Row("marginal-skip", "the default, no-return readings skipped by every method in every run", SKIP + ALL180,
        {"tracking": 50}, baseline="skip"),
    Row("lifelong", "earlier sessions only, BZ, flipping cells, learned start",
        ("--history", "earlier", "--rbpf-prior", "learned") + PAPER + COMPARE + ALL180,
        {"tracking": 50}, baseline="lifelong", reuse=("paper",),
        methods=("mcl-gt", "mcl-s", "rbpf-hmm", "mcl-tm")),
    Row("lifelong-marginal", "earlier sessions only, marginal weight, changed cells, learned start (the compare "
        "row with --history earlier)", ("--history", "earlier") + COMPARE + ALL180,
        {"tracking": 50}, baseline="lifelong",
        reuse=("lifelong", "paper"), methods=("mcl-gt", "mcl-s", "rbpf-hmm", "mcl-tm")),
]
ROWS_BY_NAME = {r.name: r for r in ROWS}
#: The bench options that decide an update's cost (benchmarks/bench_rbpf.py records them).
BENCH_KEYS = {"weight": "bz", "dynamic_rule": "flip", "static_source": "map", "max_range_policy": "compare",
              "weight_beams": 180}


def _config(d: Path) -> dict:
    from dyngrid.experiments.protocol import recorded_spec

    return recorded_spec(json.loads((d / "config.json").read_text())["experiment"])


def row_runs(row: Row, exp: str, results: Path = RESULTS):
    """``(rows, config)`` of ``row``'s ``exp``: its own rows and, for the MCL methods it lacks, its baseline's
    (checked to be the same computation); ``(None, None)`` when the row has none."""
    from dyngrid.experiments.execute import read_rows
    from dyngrid.experiments.plan import row_settings

    d = row.dir(results) / exp
    if not (d / "runs.csv").exists():
        return None, None
    rows, cfg = read_rows(d / "runs.csv"), _config(d)
    base = ROWS_BY_NAME[row.baseline].dir(results) / exp
    have = {r["method"] for r in rows}
    for m in ("mcl-gt", "mcl-s"):
        if m in have or not (base / "runs.csv").exists():
            continue
        if row_settings(_config(base), m) != row_settings(cfg, m):
            raise SystemExit(f"ablation: {base} ran {m} with other settings than {d}")
        rows += [r for r in read_rows(base / "runs.csv") if r["method"] == m]
    return rows, cfg


def _paired(rows, methods):
    """The rows of the (session, run) pairs every one of ``methods`` has."""
    keys = None
    for m in methods:
        k = {(r["session"], r["run"]) for r in rows if r["method"] == m}
        keys = k if keys is None else keys & k
    return [r for r in rows if (r["session"], r["run"]) in (keys or set()) and r["method"] in methods]


def _rate(rows, method, key) -> float | None:
    from dyngrid.experiments.report import summarize

    st = summarize(rows, methods=[method]).get(("Average", method))
    return None if st is None else st[key]


def bench_times(cfg: dict, bench: Path = BENCH) -> dict | None:
    """RBPF-HMM's and MCL's median update [ms] at 500 (tracking) and 10,000 (global) particles in the committed
    bench runs with ``cfg``'s :data:`BENCH_KEYS` on the experiments' prior map (the MCL-S map, the bench's
    default) and the spaced scans (the bench's default schedule, also of a run that records none), each from a
    run whose no-return policy (the bench's, for both filters) is RBPF-HMM's in that mode
    (:data:`dyngrid.config.RBPF_MAX_RANGE_DEFAULTS` when ``cfg`` gives none), and the files; None when no bench
    run has them."""
    from dyngrid.config import RBPF_MAX_RANGE_DEFAULTS, RBPF_WEIGHT_BEAM_PICK_DEFAULTS, RBPF_WEIGHT_BEAMS_DEFAULTS
    from dyngrid.experiments.protocol import EVERY_BEAM

    docs = []
    for f in sorted(bench.glob("bench_rbpf*.json")):
        doc = json.loads(f.read_text())
        if (doc.get("map") or {}).get("prior") == "mcl-s":
            docs.append((f, doc))
    out, files = {}, []
    for mode in ("tracking", "global"):
        want = {k: cfg.get(k, v) for k, v in BENCH_KEYS.items()}
        want["max_range_policy"] = cfg.get("rbpf_max_range_policy") or RBPF_MAX_RANGE_DEFAULTS[mode]
        wb = cfg.get("rbpf_weight_beams")
        want["weight_beams"] = RBPF_WEIGHT_BEAMS_DEFAULTS[mode] if wb is None else wb
        # how the beams were picked; the same for every pick when all of the bench's 180 are weighed
        want["weight_beam_pick"] = (None if want["weight_beams"] in EVERY_BEAM else
                                    cfg.get("rbpf_weight_beam_pick") or RBPF_WEIGHT_BEAM_PICK_DEFAULTS[mode])
        for f, doc in docs:
            setting = {s["mode"]: s for s in doc["settings"]}.get(mode)
            if setting is None or setting.get("schedule", "spaced") != "spaced":  # the option sets' scans
                continue
            have = {k: (doc.get("rbpf") or {}).get(k, v) for k, v in BENCH_KEYS.items()}
            # the beams the setting weighed (a run that records none weighed at most 180)
            have["weight_beams"] = setting.get("weight_beams", have["weight_beams"] or 180)
            # the pick (a run that records none picked evenly)
            have["weight_beam_pick"] = (None if have["weight_beams"] in EVERY_BEAM else
                                        setting.get("weight_beam_pick", "even"))
            # the policy the setting ran (the option's is null when it went by mode)
            have["max_range_policy"] = setting.get("max_range_policy") or have["max_range_policy"]
            if have == want:
                out.update({f"{mode}_{w}_ms": setting[f"{w}_update_ms_median"] for w in ("rbpf", "mcl")})
                files.append(str(f))
                break
        else:
            return None
    return {"file": ", ".join(dict.fromkeys(files)), **out}


def fig13(row: Row, results: Path = RESULTS) -> dict:
    """Fig. 13 on the experience experiment's runs (the first :data:`EXPERIENCE_RUNS` tracking runs of every
    session): RBPF-HMM's failure and that of experience maps lost when fewer than 2 of them succeed, at
    1 m / 0.5 rad (``loose``) and 0.2 m / 0.1 rad (``tight``); the experience rows are the row's own or its
    baseline's (checked to be the same computation), on the runs RBPF-HMM has."""
    from dyngrid.experiments.execute import read_rows
    from dyngrid.experiments.plan import row_settings
    from dyngrid.experiments.report import experience_curve

    out = {f"fig13_{w}_{t}": None for w in ("rbpf", "experience") for t in ("loose", "tight")}
    tracking, cfg = row_runs(row, "tracking", results)
    if tracking is None:
        return out
    rb = [r for r in tracking if r["method"] == "rbpf-hmm" and r["run"] < EXPERIENCE_RUNS]
    keys = {(r["session"], r["run"]) for r in rb}
    out["fig13_rbpf_loose"] = 1.0 - sum(bool(r["success"]) for r in rb) / len(rb)
    out["fig13_rbpf_tight"] = 1.0 - sum(bool(r["success_tight"]) for r in rb) / len(rb)
    for d in (row.dir(results) / "experience", ROWS_BY_NAME[row.baseline].dir(results) / "experience"):
        if (d / "runs.csv").exists() and row_settings(_config(d), "experience") == row_settings(cfg, "experience"):
            exp = [r for r in read_rows(d / "runs.csv") if r["method"] == "experience"
                   and (r["session"], r["run"]) in keys]
            if exp:
                for t in ("loose", "tight"):
                    out[f"fig13_experience_{t}"] = float(experience_curve(exp, t, "experience")[1][1])
                break
    return out


def table_rows(results: Path = RESULTS, bench: Path = BENCH, rows=None) -> list[dict]:
    """One dict per entry of ``rows`` (default :data:`ROWS`) with its figures (None where the row has no such
    runs)."""
    from dyngrid.experiments.report import paired_margin

    out = []
    for row in ROWS if rows is None else rows:
        rec = {"row": row.name, "label": row.label, "options": " ".join(row.options),
               "tracking_failures_by_session": None,
               "command": " && ".join(" ".join(c) for c in row.commands(results=results))}
        cfg = None
        for exp, key in (("tracking", "failure"), ("global", "success")):
            rows, c = row_runs(row, exp, results)
            cfg = cfg or c
            rec.update({f"{exp}_{k}": None for k in ("rate", "runs", "points", "points_lo", "points_hi", "ratio",
                                                      "ratio_lo", "ratio_hi")})
            if rows is None:
                continue
            ms = ("rbpf-hmm", "mcl-s") + (("mcl-gt",) if exp == "global" else ())
            rows = _paired(rows, ms)
            if not rows:
                continue
            rate = _rate(rows, "rbpf-hmm", key)
            if exp == "global":
                gt = _rate(rows, "mcl-gt", key)
                rate = rate / gt if gt else None
            pm = paired_margin(rows, "rbpf-hmm", "mcl-s", exp)
            if exp == "tracking":  # RBPF-HMM's failures per session, in the day's order
                lost = {}
                for r in rows:
                    if r["method"] == "rbpf-hmm":
                        lost[r["session"]] = lost.get(r["session"], 0) + int(bool(r["failure"]))
                rec["tracking_failures_by_session"] = " ".join(f"{k}:{v}" for k, v in sorted(lost.items()))
            rec.update({f"{exp}_rate": rate, f"{exp}_runs": pm["runs"], f"{exp}_points": pm["points"],
                        f"{exp}_points_lo": pm["ci_points"][0], f"{exp}_points_hi": pm["ci_points"][1],
                        f"{exp}_ratio": pm["ratio"], f"{exp}_ratio_lo": pm["ci_ratio"][0],
                        f"{exp}_ratio_hi": pm["ci_ratio"][1]})
        rec.update(fig13(row, results))
        t = bench_times(cfg or {}, bench) or {}
        rec.update({"bench": t.get("file"), "tracking_rbpf_ms": t.get("tracking_rbpf_ms"),
                    "tracking_mcl_ms": t.get("tracking_mcl_ms"), "global_rbpf_ms": t.get("global_rbpf_ms"),
                    "global_mcl_ms": t.get("global_mcl_ms")})
        out.append(rec)
    return out


def _pct(v) -> str:
    return "–" if v is None else f"{100 * v:.1f} %"


def _pts(v, lo, hi, scale=100.0, nd=1) -> str:
    if v is None:
        return "–"
    if lo is None:
        return f"{scale * v:.{nd}f}"

    def f(x):
        return "∞" if math.isinf(x) else f"{scale * x:.{nd}f}"

    return f"{f(v)} ({f(lo)} to {f(hi)})"


def write_table(recs, results: Path = RESULTS) -> Path:
    """``ablation.md`` (:func:`markdown`) and ``ablation.csv`` under ``results``."""
    from dyngrid.io.outputs import atomic_open, write_text

    cols = list(recs[0])
    with atomic_open(results / "ablation.csv", "w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(cols)
        for r in recs:
            w.writerow(["" if r[c] is None else r[c] for c in cols])
    path = results / "ablation.md"
    write_text(path, markdown(recs))
    return path


def markdown(recs) -> str:
    """The table of ``recs`` (:func:`table_rows`), the failures per session and the commands, as Markdown."""
    head = ("| row | `dyngrid experiment` options | tracking failure | runs | points over MCL-S (95 %) "
            "| × over MCL-S (95 %) | global success rel. to MCL-GT | runs | points over MCL-S (95 %) "
            "| Fig. 13, 15 runs: RBPF-HMM / experience maps N = 2, 1 m; 0.2 m "
            "| update [ms], 500 / 10,000 particles |")
    lines = ["# RBPF-HMM ablation", "",
             "`python experiments/ablation.py` writes this table and `ablation.csv` from the committed rows "
             "(`experiments/results/ablation/<row>/`, the protocol's in `experiments/results/`); "
             "`python experiments/ablation.py --run ROW --data DAY` runs a row's commands (listed below). "
             "Rates are the mean of the per-session rates; margins over MCL-S are paired run by run on the runs both "
             "have, with 95 % percentile bootstrap intervals over the runs within each session. Update times: "
             "the committed `bench_rbpf` run with the row's weight, dynamic cells, static cells, no-return "
             "policy and weight beams, on the experiments' MCL-S map (RBPF-HMM / MCL).", "", head,
             "|" + "---|" * (head.count("|") - 1)]
    for r in recs:
        upd = "–" if r["tracking_rbpf_ms"] is None else (
            f"{r['tracking_rbpf_ms']:.1f} / {r['global_rbpf_ms']:.1f} (MCL {r['tracking_mcl_ms']:.1f} / "
            f"{r['global_mcl_ms']:.1f})")
        lines.append(
            f"| `{r['row']}`: {r['label']} | `{r['options'] or '(none)'}` | {_pct(r['tracking_rate'])} "
            f"| {r['tracking_runs'] or '–'} "
            f"| {_pts(r['tracking_points'], r['tracking_points_lo'], r['tracking_points_hi'])} "
            f"| {_pts(r['tracking_ratio'], r['tracking_ratio_lo'], r['tracking_ratio_hi'], 1.0, 1)} "
            f"| {_pct(r['global_rate'])} | {r['global_runs'] or '–'} "
            f"| {_pts(r['global_points'], r['global_points_lo'], r['global_points_hi'])} "
            f"| {_pct(r['fig13_rbpf_loose'])} / {_pct(r['fig13_experience_loose'])}; "
            f"{_pct(r['fig13_rbpf_tight'])} / {_pct(r['fig13_experience_tight'])} | {upd} |")
    lines += ["", "RBPF-HMM's tracking failures per session, in the day's order:",
              ""]
    for r in recs:
        if r["tracking_failures_by_session"]:
            lines.append(f"- `{r['row']}`: " + ", ".join(
                kv.replace(":", " ") for kv in r["tracking_failures_by_session"].split()))
    lines += ["", "Commands that write each row's rows (then `python experiments/ablation.py`):", ""]
    for r in recs:
        lines.append(f"- `{r['row']}`: `{r['command']}`")
    return "\n".join(lines) + "\n"


def run_row(row: Row, data: str, workers: int, results: Path = RESULTS) -> None:
    """Run ``row``'s commands (its cache and its baseline's linked to the results' cache)."""
    (results / "cache").mkdir(parents=True, exist_ok=True)
    for r in {row.name, row.baseline, *(row.reuse or ())} - {"protocol"}:
        d = ROWS_BY_NAME[r].dir(results)
        d.mkdir(parents=True, exist_ok=True)
        link = d / "cache"
        if not link.exists():
            link.symlink_to(os.path.relpath(results / "cache", d))
    for cmd in row.commands(data, results, workers):
        print("+ " + " ".join(cmd), flush=True)
        subprocess.run([sys.executable, "-m", "dyngrid", *cmd[1:]], check=True)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--run", default=None, metavar="ROW", help=f"run a row: {', '.join(ROWS_BY_NAME)}")
    ap.add_argument("--data", default=DAY, help=f"the day directory (default {DAY})")
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--commands", action="store_true", help="print every row's commands and exit")
    a = ap.parse_args(argv)
    os.chdir(ROOT)
    if a.commands:
        for row in ROWS:
            for cmd in row.commands(a.data, workers=a.workers):
                print(" ".join(cmd))
        return 0
    if a.run is not None:
        if a.run not in ROWS_BY_NAME:
            ap.error(f"unknown row {a.run!r}; rows: {', '.join(ROWS_BY_NAME)}")
        run_row(ROWS_BY_NAME[a.run], a.data, a.workers)
    print(write_table(table_rows()))
    return 0


if __name__ == "__main__":
    sys.exit(main())

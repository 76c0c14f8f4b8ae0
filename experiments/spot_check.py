"""Spot check: recompute a few committed rows of an experiment from its recorded settings and compare them
with the committed ones, so a document's table can be trusted to come from the current code.

The day is the committed one (``dyngrid simulate parking-lot --out DATA --seed 0``, simulated when ``DATA`` has
no manifest; its manifest must hash as the experiment's ``config.json`` records). The maps and the
leave-one-out dynamic grids of the chosen sessions are prepared in a scratch directory (``--work``), never in
the results directory. Each chosen run is planned with the committed experiment's own settings, so it gets
the committed seed and start, and is run in this process. Every outcome column must equal the committed row's
(floats to 1e-9 relative); timing columns are not compared, RBPF-HMM's local-map statistics are printed.

Usage::

    python experiments/spot_check.py [--data /tmp/dyngrid-day] [--results experiments/results]
        [--experiment tracking] [--rows s06_1200:mcl-s:0,s06_1200:rbpf-hmm:0,s09_1500:mcl-gt:3] [--work DIR]

Exit status 0 when every row reproduces, 1 otherwise (the differing columns are printed).
"""

from __future__ import annotations

import argparse
import hashlib
import json
import math
import subprocess
import sys
import tempfile
from pathlib import Path

#: Columns a recomputed row must reproduce exactly.
OUTCOME = ("seed", "start_scan", "stop_scan", "scans", "updates", "resamples", "converged", "convergence_time_s",
           "success", "failure", "success_tight", "error_m", "error_rad", "err2_mean", "err2_var", "err_n",
           "final_error_m", "final_error_rad", "conv_error_m", "conv_error_rad", "exp_ok_loose", "exp_ok_tight")
#: Printed beside, not compared (descriptive statistics of RBPF-HMM's local maps).
INFO = ("local_map_cells_mean", "local_map_cells_max", "local_map_bytes_max", "dynamic_cells")


def same(a, b) -> bool:
    if a is None or b is None:
        return a is b
    if isinstance(a, float) or isinstance(b, float):
        if math.isnan(a) and math.isnan(b):
            return True
        return math.isclose(float(a), float(b), rel_tol=1e-9, abs_tol=1e-12)
    return a == b


def parse_rows(text: str) -> list[tuple[str, str, int]]:
    out = []
    for item in text.split(","):
        parts = item.strip().split(":")
        if len(parts) != 3 or not parts[2].isdigit():
            raise SystemExit(f"spot_check: --rows wants SESSION:METHOD:RUN items, got {item!r}")
        out.append((parts[0], parts[1], int(parts[2])))
    return out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--data", default="/tmp/dyngrid-day", help="the day (simulated with seed 0 when missing)")
    ap.add_argument("--results", default="experiments/results", help="committed results directory")
    ap.add_argument("--experiment", default="tracking")
    ap.add_argument("--rows", default="s06_1200:mcl-s:0,s06_1200:rbpf-hmm:0,s09_1500:mcl-gt:3")
    ap.add_argument("--work", default=None, help="scratch directory for the prepared maps (default: temporary)")
    a = ap.parse_args(argv)

    from dyngrid.experiments.execute import execute, read_rows, row_key
    from dyngrid.experiments.plan import plan_experiment
    from dyngrid.experiments.protocol import recorded_spec

    results = Path(a.results) / a.experiment
    config = json.loads((results / "config.json").read_text())
    data = Path(a.data)
    if not (data / "manifest.json").exists():
        print(f"simulating the day into {data} (dyngrid simulate parking-lot --seed 0) ...", flush=True)
        subprocess.run([sys.executable, "-m", "dyngrid", "simulate", "parking-lot", "--out", str(data), "--seed",
                        "0"], check=True, stdout=subprocess.DEVNULL)
    sha = hashlib.sha256((data / "manifest.json").read_bytes()).hexdigest()
    if sha != config["day"]["manifest_sha256"]:
        print(f"spot_check: {data}/manifest.json hashes {sha[:8]}…, the committed day {config['day']['manifest_sha256'][:8]}…",
              file=sys.stderr)
        return 1

    wanted = parse_rows(a.rows)
    committed = {row_key(r): r for r in read_rows(results / "runs.csv")}
    recorded = recorded_spec(config["experiment"])  # the settings under their current names and meanings
    # the recorded scalar settings as overrides; the nested ones (thresholds) are compared after planning
    spec = {k: v for k, v in recorded.items() if k not in ("name", "modes") and not isinstance(v, dict)}
    spec.update(sessions=tuple(sorted({s for s, _, _ in wanted})), methods=tuple(sorted({m for _, m, _ in wanted})),
                runs=max(r for _, _, r in wanted) + 1)
    work_ctx = tempfile.TemporaryDirectory() if a.work is None else None
    work = Path(a.work or work_ctx.name)
    try:
        plan = plan_experiment(a.experiment, data, work, spec, progress=lambda m: print("  " + m, flush=True))
        now = json.loads(json.dumps(plan.spec.to_dict()))
        differ = [k for k in recorded if k not in ("sessions", "methods", "runs") and now.get(k) != recorded[k]]
        if differ:
            print(f"spot_check: the experiment's settings differ from the recorded ones in {', '.join(differ)}",
                  file=sys.stderr)
            return 1
        keys = {(s, m, r) for s, m, r in wanted}
        tasks = [t for t in plan.tasks if (t.session, t.method, t.run) in keys]
        csv = work / "spot_check.csv"
        execute(tasks, csv, workers=1, progress=False)
        ok = True
        for row in read_rows(csv):
            key = row_key(row)
            old = committed.get(key)
            if old is None:
                print(f"{key}: no committed row", flush=True)
                ok = False
                continue
            diff = [c for c in OUTCOME if c in row and not same(row[c], old.get(c))]
            info = ", ".join(f"{c} {row[c]} (committed {old.get(c)})" for c in INFO if row.get(c) is not None)
            verdict = "reproduces" if not diff else "DIFFERS in " + ", ".join(
                f"{c}: {row[c]!r} against {old.get(c)!r}" for c in diff)
            print(f"{key[0]} {key[1]} run {key[3]}: success {row['success']}, error {row['error_m']:.4f} m — "
                  f"{verdict}" + (f"; {info}" if info else ""), flush=True)
            ok = ok and not diff
        return 0 if ok else 1
    finally:
        if work_ctx is not None:
            work_ctx.cleanup()


if __name__ == "__main__":
    raise SystemExit(main())

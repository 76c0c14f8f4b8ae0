"""Measure one run of every (experiment, method) at the paper's settings and extrapolate the full protocol.

    python experiments/run_cost.py --data DAY --out RESULTS [--session s03_0900] [--global-steps 20]
                                   [--json experiments/results/cost.json]

Each run is the harness' own :func:`dyngrid.experiments.runs.run_one` (10,000 particles global, 500 tracking,
180 beams).  Global runs are cut to ``--global-steps`` filter updates and scaled to the protocol's
``global_steps`` by the number of updates (the update cost does not depend on where the run is).  The day is
prepared first (cached under RESULTS/cache; learning one leave-one-out dynamic grid is timed too when it is
missing).  Prints a table and writes JSON: seconds per run, runs in the full protocol (12 sessions × 100
runs), and CPU-hours per experiment.  Numbers come from whatever else the machine is doing: say so.
"""

from __future__ import annotations

import argparse
import json
import os
import time
from pathlib import Path


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--data", required=True)
    ap.add_argument("--out", required=True)
    ap.add_argument("--session", default=None, help="session to time (default: the middle one)")
    ap.add_argument("--global-steps", type=int, default=20, help="updates actually run per global run")
    ap.add_argument("--only", default=None, help="comma-separated experiment:method pairs")
    ap.add_argument("--json", default=None)
    args = ap.parse_args(argv)

    from dyngrid.experiments.prepare import prepare_day, read_day
    from dyngrid.experiments.protocol import EXPERIMENTS, default_spec
    from dyngrid.experiments.runs import Task, available, run_one, run_seed

    _, sessions, _ = read_day(args.data)
    session = args.session or sessions[len(sessions) // 2].name
    tic = time.perf_counter()
    day = prepare_day(args.data, args.out, need=("mcl_s", "gt", "dynamic"), sessions=[session],
                      progress=lambda m: print(m, flush=True))
    prep_s = time.perf_counter() - tic
    only = set(args.only.split(",")) if args.only else None
    out = {"machine": f"{os.uname().nodename}, {os.cpu_count()} cores, load {os.getloadavg()[0]:.1f} at start",
           "session": session, "prepare_s_this_call": prep_s, "runs": []}
    for name in EXPERIMENTS:
        spec = default_spec(name)
        for mode in spec.modes:
            for m in spec.methods:
                if only and f"{name}:{m}" not in only:
                    continue
                if not available(m):
                    print(f"{name:10s} {m:16s} unavailable")
                    continue
                full_steps = spec.global_steps if mode == "global" else spec.tracking_steps
                s = spec.with_options(runs=1, sessions=(session,),
                                      global_steps=min(args.global_steps, spec.global_steps or 10**9))
                task = Task(name, session, m, mode, 0, run_seed(0, session, 0), s, day)
                warm = s.with_options(global_steps=2, tracking_steps=2)
                run_one(Task(name, session, m, mode, 0, task.seed, warm, day))  # warm-up: caches, loading
                t0 = time.perf_counter()
                row = run_one(task)
                wall = time.perf_counter() - t0
                steps = s.global_steps if mode == "global" else s.tracking_steps
                per_run = wall * (full_steps / steps)
                n_runs = len(sessions) * spec.runs
                rec = {"experiment": name, "mode": mode, "method": m, "particles": row["particles"],
                       "measured_updates": row["updates"], "measured_s": wall, "update_ms_median":
                       row["update_ms_median"], "run_s_full": per_run, "runs_full": n_runs,
                       "cpu_hours_full": per_run * n_runs / 3600.0, "peak_rss_mb": row["peak_rss_mb"],
                       "local_map_bytes_max": row["local_map_bytes_max"]}
                out["runs"].append(rec)
                print(f"{name:10s} {m:16s} {mode:8s} N={row['particles']:5d} {row['update_ms_median']:8.1f} ms/update "
                      f"{per_run:8.1f} s/run  x{n_runs} runs = {rec['cpu_hours_full']:7.1f} CPU-h", flush=True)
    tot = {}
    for r in out["runs"]:
        tot[r["experiment"]] = tot.get(r["experiment"], 0.0) + r["cpu_hours_full"]
    out["cpu_hours_by_experiment"] = tot
    print("CPU-hours of the full protocol (12 sessions x 100 runs; memory 3 runs):",
          ", ".join(f"{k} {v:.0f}" for k, v in tot.items()), f"— total {sum(tot.values()):.0f}")
    if args.json:
        Path(args.json).parent.mkdir(parents=True, exist_ok=True)
        Path(args.json).write_text(json.dumps(out, indent=1) + "\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

"""RBPF-HMM's update with the "changed" rule by counted transitions against the rule by rate alone.

Over several days the counted transitions add the cells a car entered once and was not seen leaving
(``dyngrid.hmm.dynamic_grid.dynamic_cells``); this times what those cells cost.  Each tracking run of the
experiment's protocol (start, seeds, 500 particles) runs twice with each rule, interleaved in one process,
on the prepared cache of a ``--history earlier`` results directory::

    python benchmarks/bench_dynamic_rule.py --data /tmp/dyngrid-week \\
        --results experiments/results/lifelong_week_transitions

(the results directory's ``cache`` prepared by its tracking command, whose settings the runs take) writes
``benchmarks/results/bench_dynamic_rule.json``: per run the median update time [ms], the dynamic cells and
the failure under each rule, and the medians over the runs.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import os
import platform
import sys
from pathlib import Path

import numpy as np

from dyngrid.io.outputs import write_json

SESSIONS = "d03_s01_0700,d04_s03_0900,d05_s05_1100,d06_s08_1400,d07_s11_1700"


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--data", default="/tmp/dyngrid-week", help="the simulated week")
    ap.add_argument("--results", required=True, help="results directory whose cache holds the prepared week")
    ap.add_argument("--sessions", default=SESSIONS, help="sessions (comma-separated, default: one a day)")
    ap.add_argument("--runs", type=int, default=1, help="runs per session and method (default 1)")
    ap.add_argument("--repeats", type=int, default=2, help="times each run is timed under each rule (default 2)")
    ap.add_argument("--out", default="benchmarks/results/bench_dynamic_rule.json")
    args = ap.parse_args(argv)

    from dyngrid.experiments import runs
    from dyngrid.experiments.plan import plan_experiment
    from dyngrid.experiments.protocol import recorded_spec

    # the settings the results directory's tracking runs were made with, on fewer sessions and runs
    config = json.loads((Path(args.results) / "tracking" / "config.json").read_text())
    settings = {k: v for k, v in recorded_spec(config["experiment"]).items()
                if k not in ("name", "modes") and not isinstance(v, (dict, list))}
    settings.update(sessions=tuple(args.sessions.split(",")), methods=("rbpf-periodic", "rbpf-hmm"),
                    runs=args.runs)
    plan = plan_experiment("tracking", args.data, args.results, settings)
    counted = runs._dynamic

    def rate_only(path):
        return dataclasses.replace(counted(path), transitions=None)

    rows = []
    for task in plan.tasks:
        row = {"session": task.session, "method": task.method, "run": task.run}
        for rule in ("counts", "rate") * args.repeats:
            runs._dynamic = counted if rule == "counts" else rate_only
            try:
                r = runs.run_one(task)
            finally:
                runs._dynamic = counted
            row.setdefault(f"{rule}_update_ms", []).append(float(r["update_ms_median"]))
            row[f"{rule}_dynamic_cells"] = int(r["dynamic_cells"])
            row[f"{rule}_failure"] = bool(r["failure"])
        for rule in ("counts", "rate"):
            row[f"{rule}_update_ms_median"] = float(np.median(row[f"{rule}_update_ms"]))
        rows.append(row)
        print(f"{task.session} {task.method} run {task.run}: counts {row['counts_update_ms_median']:.1f} ms "
              f"({row['counts_dynamic_cells']} dynamic cells), rate {row['rate_update_ms_median']:.1f} ms "
              f"({row['rate_dynamic_cells']})", flush=True)
    ratio = [r["counts_update_ms_median"] / r["rate_update_ms_median"] for r in rows]
    cells = [r["counts_dynamic_cells"] / r["rate_dynamic_cells"] for r in rows]
    out = {"command": [Path(sys.argv[0]).name] + list(argv if argv is not None else sys.argv[1:]),
           "machine": {"cpus": os.cpu_count(), "platform": platform.platform(),
                       "python": platform.python_version(), "load_average": os.getloadavg()},
           "rows": rows,
           "summary": {"runs": len(rows),
                       "counts_update_ms_median": float(np.median([r["counts_update_ms_median"] for r in rows])),
                       "rate_update_ms_median": float(np.median([r["rate_update_ms_median"] for r in rows])),
                       "time_ratio_median": float(np.median(ratio)), "time_ratio_range": [min(ratio), max(ratio)],
                       "dynamic_cells_ratio_median": float(np.median(cells)),
                       "dynamic_cells_ratio_range": [min(cells), max(cells)]}}
    write_json(args.out, out)
    s = out["summary"]
    print(f"update: counts {s['counts_update_ms_median']:.1f} ms, rate {s['rate_update_ms_median']:.1f} ms "
          f"(x{s['time_ratio_median']:.2f}, {s['time_ratio_range'][0]:.2f}-{s['time_ratio_range'][1]:.2f}); "
          f"dynamic cells x{s['dynamic_cells_ratio_median']:.2f} -> {args.out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

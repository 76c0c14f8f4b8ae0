"""Benchmark: graph SLAM and RBPF SLAM on the real logs, scored with Kümmerle et al.'s relation metric.

Usage::

    python benchmarks/bench_slam.py [--data DIR] [--methods graph,rbpf] [--datasets intel,fr079]
                                    [--particles 30] [--out benchmarks/results/bench_slam.json]

Writes one JSON record per (method, dataset): relation errors (absolute and squared, translational [m] and
rotational [deg], mean ± std), SLAM counts (SCGP hypotheses / accepted / rejected; RBPF updates /
resamplings / tile memory), wall time and the log's duration, the machine, and the resolved options.
Reference figures (Kümmerle et al. 2009): Intel graph mapping 0.031 ± 0.026 m, GMapping 0.070 ± 0.083 m;
fr079 graph mapping 0.056 ± 0.042 m, GMapping 0.061 ± 0.044 m.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import time
from pathlib import Path

DATASETS = {"intel": "intel-lab/intel", "fr079": "fr079/fr079"}
REFERENCE = {("graph", "intel"): 0.031, ("rbpf", "intel"): 0.070,
             ("graph", "fr079"): 0.056, ("rbpf", "fr079"): 0.061}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--data", default=None, help="data directory (default $DYNGRID_DATA or ../shared/data)")
    ap.add_argument("--methods", default="graph,rbpf")
    ap.add_argument("--datasets", default="intel,fr079")
    ap.add_argument("--particles", type=int, default=30)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--out", default=str(Path(__file__).parent / "results" / "bench_slam.json"))
    ap.add_argument("--save-poses", default=None, help="directory for the TUM trajectories")
    args = ap.parse_args(argv)

    from dyngrid.io.carmen import read_scanlog
    from dyngrid.io.relations import read_relations
    from dyngrid.io.tum import write_tum
    from dyngrid.metrics.relations import relation_error

    from dyngrid.pf.bench import find_data_dir

    data = Path(args.data) if args.data else find_data_dir()
    if data is None or not data.is_dir():
        raise SystemExit("data directory not found (--data DIR or $DYNGRID_DATA)")
    out = Path(args.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    records = json.loads(out.read_text()) if out.exists() else []
    for ds in args.datasets.split(","):
        log = read_scanlog(data / f"{DATASETS[ds]}.clf.bz2")
        rel = read_relations(data / f"{DATASETS[ds]}.relations")
        duration = float(log.timestamps[-1] - log.timestamps[0])
        for method in args.methods.split(","):
            t0 = time.perf_counter()
            if method == "graph":
                from dyngrid.slam.graph import GraphSlamOptions, graph_slam

                opt = GraphSlamOptions()
                res = graph_slam(log, opt)
            else:
                from dyngrid.slam.rbpf import RBPFOptions, rbpf_slam

                opt = RBPFOptions(particles=args.particles)
                res = rbpf_slam(log, opt, seed=args.seed)
            wall = time.perf_counter() - t0
            err = relation_error(log.timestamps, res.poses, rel)
            odo = relation_error(log.timestamps, log.odom, rel)
            if args.save_poses:
                Path(args.save_poses).mkdir(parents=True, exist_ok=True)
                write_tum(Path(args.save_poses) / f"{method}_{ds}.tum", log.timestamps, res.poses)
            rec = {"method": method, "dataset": ds, "scans": len(log), "log_duration_s": duration,
                   "wall_s": wall, "relations": err.as_dict(), "odometry_relations": odo.as_dict(),
                   "reference_trans_mean_m": REFERENCE.get((method, ds)), "stats": res.stats,
                   "options": opt.as_dict(), "seed": args.seed if method == "rbpf" else None,
                   "machine": {"cpus": os.cpu_count(), "platform": platform.platform(),
                               "load_avg_1min": os.getloadavg()[0]},
                   "time": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime())}
            records = [r for r in records if not (r["method"] == method and r["dataset"] == ds)] + [rec]
            out.write_text(json.dumps(records, indent=1, default=float))
            print(f"{method:5s} {ds:6s} trans {err.trans_mean:.4f} ± {err.trans_std:.4f} m "
                  f"(ref {REFERENCE.get((method, ds))}), rot {err.rot_mean:.3f} ± {err.rot_std:.3f} deg, "
                  f"wall {wall:.0f} s (log {duration:.0f} s)", flush=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

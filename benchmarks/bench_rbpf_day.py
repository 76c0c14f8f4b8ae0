"""RBPF-HMM vs MCL update cost over every session of the day, as the protocol's runs update.

For each session of the simulated day, ``benchmarks/bench_rbpf.py --schedule protocol`` times both filters side
by side in one run on the same scans: from a start drawn among the session's scans (``--seed``), updating
whenever the odometry moved 0.1 m or turned 0.1 rad, 500 particles from a Gaussian around the true pose
(timed after 10 updates) and 10,000 from a uniform start (timed from the third update, while the particles
are spread).  RBPF-HMM reads the session's leave-one-out dynamic grid, as the experiments give it
(``DYN_DIR/<session>.npz``, the ``cache/dynamic`` of ``dyngrid experiment``); the prior map is the
experiments' MCL-S map, built once.

Writes one JSON per session under ``--out-dir`` (``<session>.json``, bench_rbpf.py's format) and the summary
``--out`` (default ``benchmarks/results/bench_rbpf_day.json``): per mode the sessions' medians of MCL's and
RBPF-HMM's update [ms] and of their ratio, with min and max over the sessions.  A session whose JSON exists is
not run again (``--fresh`` runs them all), so an interrupted run resumes.  Options this script does not know
go to bench_rbpf.py (e.g. ``--weight-beam-pick even``) and are recorded as ``bench_options``; the summary's
``load_average`` holds each session run's own.

    python benchmarks/bench_rbpf_day.py --data DAY_DIR --dynamic-dir experiments/results/cache/dynamic \
        [bench_rbpf.py options]
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np

from dyngrid.io.outputs import write_json

sys.path.insert(0, str(Path(__file__).resolve().parent))

import bench_rbpf  # noqa: E402  (the per-session bench, beside this script)


def _summary(rows: list[dict]) -> dict:
    """Median, min and max over the sessions of MCL's and RBPF-HMM's update [ms] and their ratio."""
    def stat(key):
        v = np.array([r[key] for r in rows], dtype=np.float64)
        return {"median": float(np.median(v)), "min": float(v.min()), "max": float(v.max())}

    return {"sessions": len(rows), "mcl_update_ms": stat("mcl_update_ms_median"),
            "rbpf_update_ms": stat("rbpf_update_ms_median"), "ratio_rbpf_over_mcl": stat("ratio_rbpf_over_mcl")}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--data", required=True, help="day directory of 'dyngrid simulate parking-lot'")
    ap.add_argument("--dynamic-dir", required=True,
                    help="directory of the sessions' leave-one-out dynamic grids (<session>.npz)")
    ap.add_argument("--updates", type=int, default=15, help="timed updates per setting and session")
    ap.add_argument("--seed", type=int, default=7, help="start draw of each session (default 7)")
    ap.add_argument("--out-dir", default="benchmarks/results/day", help="per-session JSON files")
    ap.add_argument("--out", default="benchmarks/results/bench_rbpf_day.json")
    ap.add_argument("--fresh", action="store_true", help="run every session again")
    a, extra = ap.parse_known_args(argv)

    day = Path(a.data)
    man_path = day / "manifest.json"
    if not man_path.is_file():
        ap.error(f"{man_path}: no manifest (a day of 'dyngrid simulate parking-lot')")
    sessions = [s["name"] for s in json.loads(man_path.read_text())["sessions"]]
    dyn = Path(a.dynamic_dir)
    missing = [s for s in sessions if not (dyn / f"{s}.npz").is_file()]
    if missing:
        ap.error(f"{dyn}: no dynamic grid for {', '.join(missing)}")
    out_dir = Path(a.out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    prior = None
    per = []
    for k, name in enumerate(sessions):
        path = out_dir / f"{name}.json"
        if a.fresh or not path.is_file():
            if prior is None:
                prior = bench_rbpf._mcl_s_map(day)
            print(f"[{k + 1}/{len(sessions)}] {name}", flush=True)
            bench_rbpf.main(["--data", str(day), "--map", str(prior), "--dynamic", str(dyn / f"{name}.npz"),
                             "--session", str(k), "--schedule", "protocol", "--updates", str(a.updates),
                             "--seed", str(a.seed + k), "--out", str(path), *extra])
            res = json.loads(path.read_text())
            res["map"]["prior"] = "mcl-s"  # built once in a temporary directory
            write_json(path, res, indent=2)
        else:
            res = json.loads(path.read_text())
        per.append((name, res))
    summary = {"data": str(day), "dynamic_dir": str(dyn), "updates": a.updates, "seed": a.seed,
               "bench_options": extra, "rbpf": per[0][1]["rbpf"],
               "machine": per[0][1]["machine"],
               # each session's 1-minute load average as its run recorded it (not when this summary is written)
               "load_average": {name: res["load_average"] for name, res in per}, "modes": {}}
    for mode in ("tracking", "global"):
        rows = []
        for name, res in per:
            (row,) = [r for r in res["settings"] if r["mode"] == mode]
            rows.append(dict(row, session=name))
        summary["modes"][mode] = dict(_summary(rows), particles=rows[0]["particles"],
                                      per_session={r["session"]: {"mcl_ms": r["mcl_update_ms_median"],
                                                                  "rbpf_ms": r["rbpf_update_ms_median"],
                                                                  "ratio": r["ratio_rbpf_over_mcl"]}
                                                   for r in rows})
        s = summary["modes"][mode]
        print(f"{mode:8s} N={s['particles']:6d} over {s['sessions']} sessions: "
              f"MCL {s['mcl_update_ms']['median']:.1f} ms "
              f"({s['mcl_update_ms']['min']:.1f}-{s['mcl_update_ms']['max']:.1f}), RBPF-HMM "
              f"{s['rbpf_update_ms']['median']:.1f} ms ({s['rbpf_update_ms']['min']:.1f}-"
              f"{s['rbpf_update_ms']['max']:.1f}), x{s['ratio_rbpf_over_mcl']['median']:.2f} "
              f"({s['ratio_rbpf_over_mcl']['min']:.2f}-{s['ratio_rbpf_over_mcl']['max']:.2f})")
    out = Path(a.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    write_json(out, summary, indent=2)
    print(f"wrote {out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())

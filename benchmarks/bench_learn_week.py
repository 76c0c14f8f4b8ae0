"""Benchmark of learning a simulated week of the parking lot with both cell models (hmm and periodic).

Simulates a week (``dyngrid simulate parking-lot --days 7``: 7 days of the default 12 hourly sessions from
7:00, Monday to Sunday) unless ``--data`` names one, then runs ``dyngrid learn``'s pipeline once — read the 84
logs, ray trace every beam into per-cell records, learn the HMM rates by each of ``--methods`` (default
count and EM) and fit the FreMEn model (:mod:`dyngrid.hmm.periodic`) on the same records — and reports, per
model and rate estimator, the time of ``dyngrid learn --model hmm --method M`` (read + trace + rates) and
``--model periodic --method M`` (the same plus the fit), wall and CPU (with the load average: the machine is
shared), the peak memory of the process, and the bytes per cell of each model.  For scale it also gives, over the spot cells hit at least once in the week, the Brier
score of each model's P(occupied) at each session's start against the cell's ground truth in that session
(the sessions' maps), in sample: the HMM's stationary occupancy (of the first method) against the periodic
``p(t)``; and forward in time: both models learned (rates by counting) on the sessions before day
``--forward-day`` (default 5, a Friday), scored on that day's sessions — the HMM by its stationary occupancy
and by its belief predicted from the end of the data, the periodic model by ``p(t)``.

Usage::

    python benchmarks/bench_learn_week.py [--data DIR] [--seed 0] [--methods count,em] [--json OUT.json]

Writes JSON (default ``benchmarks/results/bench_learn_week.json``) and prints a summary.
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import sys
import tempfile
import time
from pathlib import Path

import numpy as np


def timed(fn, *a, **k):
    w0, c0 = time.perf_counter(), time.process_time()
    out = fn(*a, **k)
    return out, time.perf_counter() - w0, time.process_time() - c0


def forward(obs, manifest, data, static, geom, mask, day, popt) -> dict:
    """Brier scores on the sessions of ``day`` of the models learned on the sessions of the days before it."""
    from dyngrid.hmm.dynamic_grid import from_learn_result
    from dyngrid.hmm.learn import LearnOptions, learn_rates
    from dyngrid.hmm.periodic import learn_periodic
    from dyngrid.io.mapserver import load_map

    later = [s["name"] for s in manifest["sessions"] if s["day"] >= day]
    test = [s for s in manifest["sessions"] if s["day"] == day]
    past = obs.without(later)
    opt = LearnOptions(method="count")
    (res, w_l, _) = timed(learn_rates, past, opt, static.prob)
    pm, w_p, _ = timed(learn_periodic, past, popt, static.prob)
    dg = from_learn_result(res, geom, opt, origin=static.origin, periodic=pm)
    del past
    st = dg.stationary.ravel()[mask]
    comp = (pm.used_components().ravel() > 0)[mask]
    scores = {"hmm_stationary": [], "hmm_predicted": [], "periodic": []}
    on_comp = {k: [] for k in scores}
    for s in test:
        t = float(s["timestamp0"])
        truth = load_map(data / s["map"]).occupied_mask().ravel()[mask].astype(float)
        for k, p in (("hmm_stationary", st), ("hmm_predicted", dg.predict(None, t).ravel()[mask]),
                     ("periodic", pm.occupancy_at(t).ravel()[mask])):
            scores[k].append(float(np.mean((p - truth) ** 2)))
            if comp.any():
                on_comp[k].append(float(np.mean((p[comp] - truth[comp]) ** 2)))
    return {"train_days": f"1-{day - 1}", "test_day": day, "test_weekday": test[0]["weekday"] if test else None,
            "rates_s": w_l, "periodic_fit_s": w_p, "cells": int(mask.sum()), "cells_with_components": int(comp.sum()),
            "brier": {k: float(np.mean(v)) for k, v in scores.items()},
            "brier_per_session": scores,
            "brier_on_cells_with_components": {k: (float(np.mean(v)) if v else None) for k, v in on_comp.items()}}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--data", default=None, help="simulated week (directory with manifest.json)")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--methods", default="count,em", help="estimators of the HMM rates (comma-separated)")
    ap.add_argument("--components", type=int, default=3)
    ap.add_argument("--forward-day", type=int, default=5, help="day scored forward in time (0: none)")
    ap.add_argument("--json", default=str(Path(__file__).resolve().parent / "results" / "bench_learn_week.json"))
    args = ap.parse_args(argv)

    from dyngrid.grid.traversal import GridGeometry
    from dyngrid.hmm.dynamic_grid import from_learn_result
    from dyngrid.hmm.learn import LearnOptions, learn_rates
    from dyngrid.hmm.observations import collect_observations
    from dyngrid.hmm.periodic import PeriodicOptions, learn_periodic
    from dyngrid.io.carmen import read_scanlog
    from dyngrid.io.mapserver import load_map
    from dyngrid.sim.raster import manifest_regions

    report = {"machine": {"cpus": os.cpu_count(), "load_avg_start": os.getloadavg()},
              "command": " ".join(["python", "benchmarks/bench_learn_week.py"] + list(argv if argv is not None
                                                                                      else sys.argv[1:])),
              "options": {"seed": args.seed, "methods": args.methods, "components": args.components}}
    if args.data is None:
        tmp = tempfile.mkdtemp(prefix="dyngrid-week-")
        from dyngrid.cli.main import main as cli

        _, w, c = timed(cli, ["simulate", "parking-lot", "--days", "7", "--out", tmp, "--seed", str(args.seed),
                              "--quiet"])
        report["simulate_s"] = {"wall": w, "cpu": c}
        data = Path(tmp)
    else:
        data = Path(args.data)
    manifest = json.loads((data / "manifest.json").read_text())
    static = load_map(data / manifest["static_map"])
    geom = GridGeometry.of(static)
    paths = [data / s["log"] for s in manifest["sessions"]]
    logs, w_read, c_read = timed(lambda: [read_scanlog(p) for p in paths])
    obs, w_tr, c_tr = timed(collect_observations, logs, geom)
    n_scans = int(sum(len(g) for g in logs))
    del logs
    methods = [m for m in args.methods.split(",") if m]
    for m in methods:
        LearnOptions(method=m)  # checks the name before the long runs
    popt = PeriodicOptions(components=args.components)
    pm, w_p, c_p = timed(learn_periodic, obs, popt, static.prob)
    shared_w, shared_c = w_read + w_tr, c_read + c_tr
    report.update(data=str(data), days=len(manifest.get("days", [1])), sessions=len(paths), scans=n_scans,
                  records=obs.num_records, cells=geom.num_cells, resolution=geom.resolution,
                  read_s={"wall": w_read, "cpu": c_read}, trace_s={"wall": w_tr, "cpu": c_tr},
                  periodic_fit_s={"wall": w_p, "cpu": c_p}, hmm={}, periodic={})
    dg = None
    for m in methods:
        opt = LearnOptions(method=m)
        res, w_l, c_l = timed(learn_rates, obs, opt, static.prob)
        g = from_learn_result(res, geom, opt, origin=static.origin, periodic=pm)
        bpc = g.bytes_per_cell()
        report["hmm"][m] = {"learn_s": {"wall": w_l, "cpu": c_l},
                            "total_s": {"wall": shared_w + w_l, "cpu": shared_c + c_l},
                            "bytes_per_cell": bpc["hmm"], "dynamic_cells": int(g.dynamic_mask().sum())}
        report["periodic"][m] = {"total_s": {"wall": shared_w + w_l + w_p, "cpu": shared_c + c_l + c_p},
                                 "bytes_per_cell": bpc["periodic"],
                                 "bytes_per_cell_with_rates": bpc["periodic"] + bpc["hmm"]}
        dg = g if dg is None else dg
    seen = dg.observations > 0
    used = pm.used_components()[seen]
    report["cells_observed"] = int(seen.sum())
    report["periodic_observed_cells_by_components"] = {str(k): int((used == k).sum())
                                                       for k in range(pm.components + 1)}
    # in-sample Brier score over the spot cells hit at least once (truth: the sessions' maps)
    reg = manifest_regions(manifest)
    spot = reg["spot"].ravel() >= 0
    hit = np.zeros(geom.num_cells, dtype=bool)
    cells_of_rec = np.repeat(np.arange(geom.num_cells), np.diff(obs.cell_offsets))
    hit[cells_of_rec[obs.hit == 1]] = True
    del cells_of_rec
    mask = spot & hit & ~static.occupied_mask().ravel()
    if args.forward_day > 1:
        report["forward"] = forward(obs, manifest, data, static, geom, mask, args.forward_day, popt)
    del obs
    st = dg.stationary.ravel()[mask]
    b_h, b_p, b_h_comp, b_p_comp = [], [], [], []
    comp = (pm.used_components().ravel() > 0)[mask]
    for s in manifest["sessions"]:
        truth = load_map(data / s["map"]).occupied_mask().ravel()[mask].astype(float)
        p = pm.occupancy_at(float(s["timestamp0"])).ravel()[mask]
        b_h.append(np.mean((st - truth) ** 2))
        b_p.append(np.mean((p - truth) ** 2))
        if comp.any():
            b_h_comp.append(np.mean((st[comp] - truth[comp]) ** 2))
            b_p_comp.append(np.mean((p[comp] - truth[comp]) ** 2))
    report["in_sample_brier_spot_cells_hit"] = {
        "cells": int(mask.sum()), "hmm_stationary": float(np.mean(b_h)), "periodic": float(np.mean(b_p)),
        "cells_with_components": int(comp.sum()),
        "hmm_stationary_on_those": float(np.mean(b_h_comp)) if b_h_comp else None,
        "periodic_on_those": float(np.mean(b_p_comp)) if b_p_comp else None}
    report["peak_rss_mb"] = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0
    report["machine"]["load_avg_end"] = os.getloadavg()
    Path(args.json).parent.mkdir(parents=True, exist_ok=True)
    Path(args.json).write_text(json.dumps(report, indent=1) + "\n")
    print(f"{report['sessions']} sessions over {report['days']} days, {n_scans} scans, {report['records']:,} "
          f"records, {report['cells_observed']} of {report['cells']} cells observed; peak "
          f"{report['peak_rss_mb']:.0f} MB")
    print(f"read {w_read:.1f} s, trace {w_tr:.1f} s, periodic fit {w_p:.1f} s (wall; CPU {c_read:.1f}, {c_tr:.1f}, "
          f"{c_p:.1f} s)")
    for m in methods:
        h, p = report["hmm"][m], report["periodic"][m]
        print(f"--method {m}: rates {h['learn_s']['wall']:.1f} s wall ({h['learn_s']['cpu']:.1f} s CPU); "
              f"--model hmm {h['total_s']['wall']:.1f} s wall ({h['total_s']['cpu']:.1f} s CPU), "
              f"{h['bytes_per_cell']:.0f} bytes/cell; --model periodic {p['total_s']['wall']:.1f} s wall "
              f"({p['total_s']['cpu']:.1f} s CPU), {p['bytes_per_cell']:.0f} bytes/cell "
              f"({p['bytes_per_cell_with_rates']:.0f} with the rates)")
    print(f"observed cells by periodic components used: {report['periodic_observed_cells_by_components']}")
    b = report["in_sample_brier_spot_cells_hit"]
    print(f"in-sample Brier, {b['cells']} spot cells hit: hmm stationary {b['hmm_stationary']:.4f}, periodic "
          f"{b['periodic']:.4f}; on the {b['cells_with_components']} with components "
          f"{b['hmm_stationary_on_those']}, {b['periodic_on_those']}")
    if "forward" in report:
        f = report["forward"]
        print(f"forward: learned on days {f['train_days']}, scored on day {f['test_day']} ({f['test_weekday']}), "
              f"{f['cells']} spot cells: Brier " + ", ".join(f"{k} {v:.4f}" for k, v in f["brier"].items())
              + f"; on the {f['cells_with_components']} with components "
              + ", ".join(f"{k} {v:.4f}" for k, v in f["brier_on_cells_with_components"].items() if v is not None))
    print(f"wrote {args.json}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

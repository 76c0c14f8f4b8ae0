"""Benchmark and check of dynamic-grid learning on the simulated parking-lot day.

Runs ``dyngrid learn``'s pipeline (read the 12 session logs, ray trace every beam, learn per-cell rates by EM
and by counting) on a simulated day, times every stage (wall and CPU, with the load average: the machine is
shared), and checks the learned map against the simulator's truth from ``manifest.json``:

* wall cells (occupied in the static map of the empty lot, observed): stationary occupancy > 0.9;
* lane cells (inside the manifest's lane rectangles, outside every spot, free in the static map, observed):
  stationary occupancy < 0.1;
* wall cells, two definitions: cells whose centre lies inside a static polygon (the wall itself), and the
  cells the static map marks occupied (its conservative rasteriser also marks cells a wall face only touches);
* spot cells: Pearson correlation between a cell's stationary occupancy and the fraction of the sessions
  its spot was occupied (manifest ``spots.occupied_fraction``), over the observed cells of all spots and over
  the spot cells hit at least once; the same against each cell's own ground-truth fraction (the sessions'
  ground-truth maps); and per spot (mean over its hit cells, and over all its observed cells, beside the
  same mean of the truth).  Occlusion: of the (spot cell, session) pairs a car covers, the share that has any
  record and the share that has a hit (a 2D laser sees a parked car's near outline only).  For scale, the
  same Pearson computed from the simulator's *truth* (each cell's ground-truth fraction against its spot's fraction): the ceiling of any
  per-cell map on this criterion — a car (1.6–2.0 m × 3.6–5.2 m) covers 49–80 % of its 2.5 m × 5 m spot,
  at a different offset each time, and a 2D laser sees only the outline facing it.

Usage::

    python benchmarks/bench_learn.py [--data DIR] [--seed 0] [--methods em,count] [--json OUT.json]
                                     [--h-o 0.9 --h-f 0.1] [--png FIG.png]

Without ``--data`` it simulates the day first (``dyngrid simulate parking-lot``, 12 sessions) into a temporary
directory.  Writes JSON (default ``benchmarks/results/bench_learn.json``) and prints a summary.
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


def cell_centres(gm):
    h, w = gm.shape
    iy, ix = np.mgrid[0:h, 0:w]
    return gm.cell_to_world(ix.ravel(), iy.ravel())


def inside_any(points, polygons):
    from matplotlib.path import Path as MPath

    m = np.zeros(len(points), dtype=bool)
    for poly in polygons:
        m |= MPath(np.asarray(poly, float)).contains_points(points)
    return m


def evaluate(dg, static, manifest, hits_per_session, gt_fraction, records_per_session=None, gt_per_session=None):
    """The issue's checks on one learned grid; returns a dict of figures.

    ``hits_per_session`` (C, S): hit records per cell and session; ``gt_fraction`` (C,): fraction of the
    sessions each cell is occupied in the simulator's ground-truth maps.  With ``records_per_session`` (C, S)
    and ``gt_per_session`` (C, S, bool) it also measures occlusion: of the (cell, session) pairs in which a
    spot cell is covered by a car, the share with any record and the share with a hit.
    """
    from matplotlib.path import Path as MPath

    pi = dg.stationary.ravel()
    seen = dg.observations.ravel() > 0
    pts = cell_centres(static)
    spots = manifest["spots"]
    frac = np.asarray(spots["occupied_fraction"], float)
    spot_id = np.full(len(pts), -1)
    for k, poly in enumerate(spots["polygons"]):
        spot_id[MPath(np.asarray(poly, float)).contains_points(pts)] = k
    static_occ = static.occupied_mask().ravel()
    static_free = static.free_mask().ravel()
    inside_static = inside_any(pts, [p for o in manifest["static_objects"] for p in o["polygons"]])
    hit_any = hits_per_session.sum(axis=1) > 0
    seen_sessions = dg.observations.ravel()  # records; sessions seen computed by the caller
    walls_centre = inside_static & seen
    walls_raster = static_occ & seen
    lanes = inside_any(pts, manifest["lanes"]) & (spot_id < 0) & static_free & seen
    spot_seen = (spot_id >= 0) & seen & ~static_occ
    spot_hit = spot_seen & hit_any

    def pearson(mask, truth):
        return float(np.corrcoef(pi[mask], truth[mask])[0, 1]) if mask.sum() > 2 else float("nan")

    def truth_pearson(mask, a, b):
        return float(np.corrcoef(a[mask], b[mask])[0, 1]) if mask.sum() > 2 else float("nan")

    spot_frac = np.where(spot_id >= 0, frac[np.maximum(spot_id, 0)], np.nan)
    out = {
        "wall_cells_centre_in_wall": int(walls_centre.sum()),
        "wall_centre_frac_above_0.9": float((pi[walls_centre] > 0.9).mean()),
        "wall_cells_static_map_occupied": int(walls_raster.sum()),
        "wall_raster_frac_above_0.9": float((pi[walls_raster] > 0.9).mean()),
        "wall_raster_median": float(np.median(pi[walls_raster])),
        "lane_cells": int(lanes.sum()),
        "lane_frac_below_0.1": float((pi[lanes] < 0.1).mean()),
        "lane_median": float(np.median(pi[lanes])),
        "spot_cells_observed": int(spot_seen.sum()),
        "spot_pearson_observed_vs_spot_fraction": pearson(spot_seen, spot_frac),
        "spot_cells_hit": int(spot_hit.sum()),
        "spot_pearson_hit_vs_spot_fraction": pearson(spot_hit, spot_frac),
        "spot_pearson_hit_vs_cell_gt_fraction": pearson(spot_hit, gt_fraction),
        # the ceiling of the per-cell criterion: the simulator's own per-cell truth against the spot fraction
        "truth_pearson_observed_spot_cells_vs_spot_fraction": truth_pearson(spot_seen, gt_fraction, spot_frac),
        "truth_pearson_ever_occupied_spot_cells_vs_spot_fraction":
            truth_pearson(spot_seen & (gt_fraction > 0), gt_fraction, spot_frac),
        "dynamic_cells": int(dg.dynamic_mask().sum()),
        "dynamic_cells_in_spots": int((dg.dynamic_mask().ravel() & (spot_id >= 0)).sum()),
    }
    del seen_sessions
    means = np.array([pi[(spot_id == k) & spot_hit].mean() if ((spot_id == k) & spot_hit).any() else np.nan
                      for k in range(len(frac))])
    ok = np.isfinite(means)
    out["spot_mean_of_hit_cells_pearson_per_spot"] = float(np.corrcoef(means[ok], frac[ok])[0, 1])
    # per spot, over all its observed cells: the learned map's mean and the simulator's truth's mean
    learned = np.array([pi[(spot_id == k) & spot_seen].mean() if ((spot_id == k) & spot_seen).any() else np.nan
                        for k in range(len(frac))])
    truth = np.array([gt_fraction[spot_id == k].mean() if (spot_id == k).any() else np.nan
                      for k in range(len(frac))])
    ok = np.isfinite(learned) & np.isfinite(truth)
    out["spot_mean_of_observed_cells_pearson_per_spot"] = float(np.corrcoef(learned[ok], frac[ok])[0, 1])
    out["truth_spot_mean_pearson_per_spot"] = float(np.corrcoef(truth[ok], frac[ok])[0, 1])
    if records_per_session is not None and gt_per_session is not None:
        cover = gt_per_session[spot_id >= 0] & ~static_occ[spot_id >= 0, None]
        n = int(cover.sum())
        out["spot_cell_sessions_covered"] = n
        out["covered_share_with_records"] = float((records_per_session[spot_id >= 0] > 0)[cover].sum() / n)
        out["covered_share_with_hits"] = float((hits_per_session[spot_id >= 0] > 0)[cover].sum() / n)
    return out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--data", default=None, help="simulated day directory (with manifest.json)")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--methods", default="em,count")
    ap.add_argument("--json", default=str(Path(__file__).resolve().parent / "results" / "bench_learn.json"))
    ap.add_argument("--png", default=None, help="draw the EM result to this PNG")
    ap.add_argument("--h-o", type=float, default=0.9, help="P(hit | occupied) of the learner (default 0.9)")
    ap.add_argument("--h-f", type=float, default=0.1, help="P(hit | free) of the learner (default 0.1)")
    args = ap.parse_args(argv)

    from dyngrid.grid.traversal import GridGeometry
    from dyngrid.hmm.dynamic_grid import from_learn_result
    from dyngrid.hmm.learn import LearnOptions, learn_rates
    from dyngrid.hmm.observations import collect_observations
    from dyngrid.io.carmen import read_scanlog
    from dyngrid.io.mapserver import load_map

    report = {"machine": {"cpus": os.cpu_count(), "load_avg_start": os.getloadavg()},
              "command": " ".join(["python", "benchmarks/bench_learn.py"] + list(argv if argv is not None
                                                                                 else sys.argv[1:])),
              "options": {"h_o": args.h_o, "h_f": args.h_f, "seed": args.seed}}
    if args.data is None:
        tmp = tempfile.mkdtemp(prefix="dyngrid-lot-")
        from dyngrid.cli.main import main as cli

        _, w, c = timed(cli, ["simulate", "parking-lot", "--out", tmp, "--seed", str(args.seed), "--quiet"])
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
    n_cells = geom.num_cells
    cell_of = np.repeat(np.arange(n_cells), np.diff(obs.cell_offsets))
    sess_of = obs.scan_session[obs.scan]
    flat = cell_of * len(logs) + sess_of  # (cell, session) of each record
    recs_ps = np.bincount(flat, minlength=n_cells * len(logs)).reshape(n_cells, len(logs))
    hits_ps = np.bincount(flat[obs.hit == 1], minlength=n_cells * len(logs)).reshape(n_cells, len(logs))
    del cell_of, sess_of, flat
    gt_ps = np.stack([load_map(data / s["map"]).occupied_mask().ravel() for s in manifest["sessions"]], axis=1)
    gt = gt_ps.mean(axis=1)
    report.update(data=str(data), sessions=len(logs), scans=int(sum(len(g) for g in logs)),
                  records=obs.num_records, cells=geom.num_cells, resolution=geom.resolution,
                  read_s={"wall": w_read, "cpu": c_read}, trace_s={"wall": w_tr, "cpu": c_tr})
    for method in args.methods.split(","):
        opt = LearnOptions(method=method, h_o=args.h_o, h_f=args.h_f)
        res, w, c = timed(learn_rates, obs, opt, static.prob)
        dg = from_learn_result(res, geom, opt, origin=static.origin)
        seen = res.observed > 0
        entry = {"learn_s": {"wall": w, "cpu": c},
                 "total_s": {"wall": w_read + w_tr + w, "cpu": c_read + c_tr + c},
                 "cells_observed": int(seen.sum())}
        if method == "em":
            entry["em_iterations_median"] = float(np.median(res.iterations[seen]))
            entry["em_iterations_max"] = int(res.iterations[seen].max())
            if args.png:
                p = Path(tempfile.mkdtemp()) / "dyn.npz"
                dg.save(p)
                from dyngrid.hmm.plot import show_dynamic

                show_dynamic(p, args.png, title=f"parking-lot day, 12 sessions, EM ({geom.resolution:g} m)")
        entry.update(evaluate(dg, static, manifest, hits_ps, gt, recs_ps, gt_ps))
        report[method] = entry
    report["peak_rss_mb"] = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0
    report["machine"]["load_avg_end"] = os.getloadavg()
    Path(args.json).parent.mkdir(parents=True, exist_ok=True)
    Path(args.json).write_text(json.dumps(report, indent=1) + "\n")
    print(f"{report['sessions']} sessions, {report['scans']} scans, {report['records']:,} records on "
          f"{geom.width}x{geom.height} cells; read {w_read:.1f} s, trace {w_tr:.1f} s wall ({c_tr:.1f} s CPU)")
    for method in args.methods.split(","):
        e = report[method]
        print(f"  {method:5s}: learn {e['learn_s']['wall']:.1f} s wall ({e['learn_s']['cpu']:.1f} s CPU), total "
              f"{e['total_s']['wall']:.1f} s wall ({e['total_s']['cpu']:.1f} s CPU)")
        print(f"         walls >0.9: {e['wall_centre_frac_above_0.9']:.3f} of cells centred in a wall, "
              f"{e['wall_raster_frac_above_0.9']:.3f} of static-map occupied cells; lanes <0.1: "
              f"{e['lane_frac_below_0.1']:.3f} (median {e['lane_median']:.4f})")
        print(f"         spot Pearson: observed cells vs spot fraction "
              f"{e['spot_pearson_observed_vs_spot_fraction']:.3f}; hit cells vs spot fraction "
              f"{e['spot_pearson_hit_vs_spot_fraction']:.3f}, vs cell GT fraction "
              f"{e['spot_pearson_hit_vs_cell_gt_fraction']:.3f}; per spot {e['spot_mean_of_hit_cells_pearson_per_spot']:.3f};"
              f" dynamic cells {e['dynamic_cells']}")
        print(f"         ceiling (the simulator's per-cell truth vs spot fraction): observed spot cells "
              f"{e['truth_pearson_observed_spot_cells_vs_spot_fraction']:.3f}, ever-occupied spot cells "
              f"{e['truth_pearson_ever_occupied_spot_cells_vs_spot_fraction']:.3f}")
        print(f"         per spot (mean over its observed cells): learned {e['spot_mean_of_observed_cells_pearson_per_spot']:.3f}, "
              f"the truth {e['truth_spot_mean_pearson_per_spot']:.3f}; of the {e['spot_cell_sessions_covered']:,} "
              f"(spot cell, session) pairs a car covers, {e['covered_share_with_records']:.1%} have a record, "
              f"{e['covered_share_with_hits']:.1%} a hit")
    print(f"  peak RSS {report['peak_rss_mb']:.0f} MB, load average {report['machine']['load_avg_start']} → "
          f"{report['machine']['load_avg_end']}; JSON: {args.json}")
    return 0


if __name__ == "__main__":
    sys.exit(main())

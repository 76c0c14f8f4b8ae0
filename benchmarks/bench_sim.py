"""Time to generate the simulated parking-lot day (12 hourly sessions), with a breakdown per stage.

Usage::

    python benchmarks/bench_sim.py [--sessions 12] [--duration 180] [--repeats 2] [--json benchmarks/results/bench_sim.json]

Each repeat runs ``dyngrid.sim.day.simulate_day`` into a fresh temporary directory (logs, maps, labels,
manifest: everything ``dyngrid simulate parking-lot`` writes).  The first repeat of a fresh process includes
loading (or, on a new machine, compiling) the numba kernels; the compile is also measured separately by
calling the kernels once before the timed runs.  Stage times come from one extra instrumented session loop:
laser rendering, noise/odometry, map rasterisation and writing.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--sessions", type=int, default=12)
    ap.add_argument("--duration", type=float, default=180.0)
    ap.add_argument("--repeats", type=int, default=2)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--json", default="benchmarks/results/bench_sim.json")
    args = ap.parse_args(argv)

    t0 = time.perf_counter()
    from dyngrid.sim.day import parking_world, populate, simulate_day, simulate_session, write_session_log
    from dyngrid.sim.raster import world_map
    from dyngrid.sim.render import fixed_scene, render

    render(np.zeros((1, 3)), np.zeros(1), fixed_scene(np.array([[1.0, -1, 1, 1]]), np.zeros((0, 3))), 5.0)
    w0 = parking_world(1, 7, 5.0)
    world_map(w0, 0.0)
    t_warm = time.perf_counter() - t0

    runs = []
    for _ in range(args.repeats):
        with tempfile.TemporaryDirectory() as d:
            w = parking_world(args.sessions, 7.0, args.duration)
            t = time.perf_counter()
            man = simulate_day(w, d, seed=args.seed)
            runs.append(time.perf_counter() - t)
            size = sum(f.stat().st_size for f in Path(d).iterdir())
    scans = sum(s["scans"] for s in man["sessions"])

    # stage breakdown on one instrumented pass
    w, _ = populate(parking_world(args.sessions, 7.0, args.duration), args.seed)
    st = {"simulate_session": 0.0, "rasterise_map": 0.0, "write_log": 0.0}
    with tempfile.TemporaryDirectory() as d:
        for k, s in enumerate(w.sessions):
            t = time.perf_counter()
            res = simulate_session(w, k, args.seed)
            st["simulate_session"] += time.perf_counter() - t
            t = time.perf_counter()
            world_map(w, s.start)
            st["rasterise_map"] += time.perf_counter() - t
            t = time.perf_counter()
            write_session_log(os.path.join(d, "x.log"), res, w.laser)
            st["write_log"] += time.perf_counter() - t
    from dyngrid.sim.render import session_scene

    s = w.sessions[0]
    res = simulate_session(w, 0, args.seed)
    scene = session_scene(w, s.start, res.timestamps - res.timestamps[0] + s.start)
    t = time.perf_counter()
    render(res.true_pose, w.laser.angles, scene, w.laser.max_range)
    t_render = time.perf_counter() - t
    n_geom = len(scene.segs) + len(scene.circles)

    out = {
        "benchmark": "bench_sim", "machine": platform.platform(), "cpus": os.cpu_count(),
        "python": platform.python_version(), "sessions": args.sessions, "duration_s": args.duration,
        "scans": scans, "output_bytes": size, "warmup_s": round(t_warm, 3),
        "day_s": [round(v, 3) for v in runs], "day_median_s": round(float(np.median(runs)), 3),
        "stages_s": {k: round(v, 3) for k, v in st.items()},
        "render_session1": {"scans": len(res.timestamps), "beams": int(w.laser.beams),
                            "segments_and_discs": n_geom, "seconds": round(t_render, 4),
                            "rays_per_s": round(len(res.timestamps) * w.laser.beams / t_render)},
        "parked_cars": [s["parked_cars"] for s in man["sessions"]],
        "endpoints_on_occupied": [s["endpoints_on_occupied"] for s in man["sessions"]],
        "endpoints_within_one_cell": [s["endpoints_within_one_cell"] for s in man["sessions"]],
        "odometry_end_error_m": [s["odometry"]["end_error_m"] for s in man["sessions"]],
        "odometry_end_error_deg": [s["odometry"]["end_error_deg"] for s in man["sessions"]],
        "distance_m": [s["odometry"]["distance_m"] for s in man["sessions"]],
    }
    Path(args.json).parent.mkdir(parents=True, exist_ok=True)
    Path(args.json).write_text(json.dumps(out, indent=1) + "\n")
    print(f"{args.sessions} sessions x {args.duration:.0f} s: {scans} scans, {size / 1e6:.1f} MB; "
          f"day in {out['day_median_s']:.2f} s (runs {out['day_s']}), warm-up {t_warm:.2f} s")
    print("stages [s]: " + ", ".join(f"{k} {v:.2f}" for k, v in out["stages_s"].items()))
    r = out["render_session1"]
    print(f"render: {r['rays_per_s'] / 1e6:.2f} M rays/s against {r['segments_and_discs']} segments+discs")
    print(f"parked cars per session: {out['parked_cars']}")
    print(f"end points on occupied cells: min {min(out['endpoints_on_occupied']):.3f}, "
          f"within one cell: min {min(out['endpoints_within_one_cell']):.4f}")
    print(f"odometry end error: {np.mean(out['odometry_end_error_m']):.2f} m, "
          f"{np.mean(out['odometry_end_error_deg']):.1f} deg (mean over sessions, "
          f"{np.mean(out['distance_m']):.0f} m driven each); JSON: {args.json}")
    return 0


if __name__ == "__main__":
    sys.exit(main())

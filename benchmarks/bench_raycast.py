"""Ray casting throughput: rays per second of each method on a procedural indoor map.

The map (``indoor_map``): 800 × 800 cells at 0.05 m (40 m × 40 m), an outer wall, a 4 × 4 block of rooms
(about 8.5 m × 8.5 m each, 0.15 m walls) separated by 1.6 m corridors, one or two 0.9 m doorways per room
wall, and clutter inside the rooms (tables/cabinets 0.3–1.2 m, 0.1–0.2 m pillars), seeded.  About 88 % of
the cells are free.  Laser poses are drawn uniformly over free cells at least 0.3 m from an obstacle, with
uniform headings; each pose casts 180 beams over 180° (1° apart), max range 12 m.

Usage::

    python benchmarks/bench_raycast.py [--particles 2000] [--repeats 7] [--threads 1 2] [--map MAP.yaml]
                                       [--json out.json]

``--map`` takes a ROS map_server YAML instead (e.g. one built by ``dyngrid map`` from the Intel data).

Prints a summary and writes JSON: median rays/s over the repeats per method and thread count (wall clock),
the same per CPU-second (``time.process_time``, summed over threads), the load average before and after
(this 2-core machine is shared: under load the wall-clock figure drops, the per-CPU-second one much less),
the mean ray length and the error of the approximate marcher against the exact result.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from dyngrid.grid import GridMap  # noqa: E402


def indoor_map(seed: int = 7, size: int = 800, resolution: float = 0.05) -> GridMap:
    """Procedural office-like map (see module docstring); 1.0 = occupied, 0.0 = free."""
    rng = np.random.default_rng(seed)
    occ = np.zeros((size, size), dtype=bool)
    r = resolution

    def box(x0, y0, x1, y1):
        i0, i1 = int(round(y0 / r)), int(round(y1 / r))
        j0, j1 = int(round(x0 / r)), int(round(x1 / r))
        occ[max(i0, 0):min(i1, size), max(j0, 0):min(j1, size)] = True

    def clear(x0, y0, x1, y1):
        i0, i1 = int(round(y0 / r)), int(round(y1 / r))
        j0, j1 = int(round(x0 / r)), int(round(x1 / r))
        occ[max(i0, 0):min(i1, size), max(j0, 0):min(j1, size)] = False

    L = size * r
    wt = 0.15  # wall thickness [m]
    box(0, 0, L, wt), box(0, L - wt, L, L), box(0, 0, wt, L), box(L - wt, 0, L, L)
    n = 4
    corridor = 1.6
    room = (L - 2 * wt - (n + 1) * corridor) / n
    for a in range(n):
        for b in range(n):
            x0 = wt + corridor + a * (room + corridor)
            y0 = wt + corridor + b * (room + corridor)
            x1, y1 = x0 + room, y0 + room
            box(x0, y0, x1, y0 + wt), box(x0, y1 - wt, x1, y1)
            box(x0, y0, x0 + wt, y1), box(x1 - wt, y0, x1, y1)
            # doorways: every wall gets one, some a second
            for side in range(4):
                for _ in range(1 + int(rng.random() < 0.4)):
                    u = rng.uniform(0.8, room - 1.7)
                    if side == 0:
                        clear(x0 + u, y0 - 0.01, x0 + u + 0.9, y0 + wt + 0.01)
                    elif side == 1:
                        clear(x0 + u, y1 - wt - 0.01, x0 + u + 0.9, y1 + 0.01)
                    elif side == 2:
                        clear(x0 - 0.01, y0 + u, x0 + wt + 0.01, y0 + u + 0.9)
                    else:
                        clear(x1 - wt - 0.01, y0 + u, x1 + 0.01, y0 + u + 0.9)
            # furniture along the walls and in the middle, pillars
            for _ in range(rng.integers(4, 9)):
                w, h = rng.uniform(0.3, 1.2, 2)
                cx = rng.uniform(x0 + 0.6, x1 - 0.6 - w)
                cy = rng.uniform(y0 + 0.6, y1 - 0.6 - h)
                box(cx, cy, cx + w, cy + h)
            for _ in range(rng.integers(2, 6)):
                d = rng.uniform(0.1, 0.2)
                cx, cy = rng.uniform(x0 + 0.5, x1 - 0.5, 2)
                box(cx, cy, cx + d, cy + d)
    # a few pillars in the corridors
    for _ in range(20):
        cx, cy = rng.uniform(1.0, L - 1.0, 2)
        box(cx, cy, cx + 0.2, cy + 0.2)
    return GridMap(occ.astype(np.float32), resolution, (0.0, 0.0, 0.0), source="indoor_map")


def free_poses(gridmap: GridMap, n: int, seed: int = 1, clearance: float = 0.3) -> np.ndarray:
    """``n`` poses uniformly over known free cells at least ``clearance`` [m] from obstacles, uniform headings."""
    from dyngrid.grid.distance import distance_field

    rng = np.random.default_rng(seed)
    d = distance_field(gridmap, threshold=0.5)
    iy, ix = np.nonzero((d >= clearance) & gridmap.free_mask())
    k = rng.integers(0, ix.size, n)
    xy = gridmap.cell_to_world(ix[k], iy[k]) + rng.uniform(-0.5, 0.5, (n, 2)) * gridmap.resolution
    return np.column_stack([xy, rng.uniform(-np.pi, np.pi, n)])


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--particles", type=int, default=2000)
    ap.add_argument("--beams", type=int, default=180)
    ap.add_argument("--max-range", type=float, default=12.0)
    ap.add_argument("--repeats", type=int, default=7)
    ap.add_argument("--threads", type=int, nargs="*", default=None,
                    help="thread counts to measure (default: 1 and all cores)")
    ap.add_argument("--methods", nargs="*", default=["exact", "dda", "march"])
    ap.add_argument("--map", default=None, help="map_server YAML instead of the procedural map")
    ap.add_argument("--json", default="benchmarks/results/bench_raycast.json")
    args = ap.parse_args(argv)

    import numba

    from dyngrid.config import set_threads
    from dyngrid.grid.raycast import RayCaster

    if args.map:
        from dyngrid.io.mapserver import load_map

        m = load_map(args.map)
        map_name = f"{args.map} ({m.width}x{m.height} @ {m.resolution} m)"
    else:
        m = indoor_map()
        map_name = "procedural indoor 800x800 @ 0.05 m (bench_raycast.indoor_map)"
    poses = free_poses(m, args.particles)
    angles = np.linspace(-np.pi / 2, np.pi / 2, args.beams)
    threads = args.threads or sorted({1, numba.config.NUMBA_NUM_THREADS})
    rays = poses.shape[0] * angles.shape[0]
    result = {"benchmark": "raycast", "map": map_name,
              "free_fraction": float(m.free_mask().mean()), "particles": int(poses.shape[0]),
              "beams": int(args.beams), "max_range_m": args.max_range, "repeats": args.repeats,
              "machine": {"cpu_count": numba.config.NUMBA_NUM_THREADS, "platform": platform.platform()},
              "methods": {}}
    result["loadavg_before"] = os.getloadavg()
    ref = None
    for method in args.methods:
        rc = RayCaster(m, threshold=0.6, max_range=args.max_range, method=method)
        out = rc.cast(poses[:4], angles)  # compile / load cache
        out = np.empty((poses.shape[0], angles.shape[0]))
        entry = {}
        for nt in threads:
            set_threads(nt)
            times, cpu = [], []
            for _ in range(args.repeats):
                t0, c0 = time.perf_counter(), time.process_time()
                rc.cast(poses, angles, out=out)
                times.append(time.perf_counter() - t0)
                cpu.append(time.process_time() - c0)
            med = float(np.median(times))
            entry[str(nt)] = {"rays_per_s": rays / med, "rays_per_cpu_s": rays / float(np.median(cpu)),
                              "median_s": med, "times_s": times, "cpu_s": cpu}
        if method == "exact":
            ref = out.copy()
            result["mean_range_m"] = float(ref.mean())
            result["max_range_fraction"] = float((ref >= args.max_range).mean())
        elif ref is not None:
            err = np.abs(out - ref)
            entry["abs_error_vs_exact_m"] = {"mean": float(err.mean()), "p99": float(np.quantile(err, 0.99)),
                                             "max": float(err.max()), "identical": bool((err == 0).all())}
        result["methods"][method] = entry
    set_threads(None)
    result["loadavg_after"] = os.getloadavg()

    path = Path(args.json)
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(result, indent=2))
    print(f"map: {result['map']}, free {result['free_fraction']:.0%}; {poses.shape[0]} poses x {args.beams} beams, "
          f"max range {args.max_range} m, mean range {result.get('mean_range_m', float('nan')):.2f} m; "
          f"load average {result['loadavg_before'][0]:.1f} -> {result['loadavg_after'][0]:.1f}")
    for method, entry in result["methods"].items():
        line = ", ".join(f"{nt} thr {e['rays_per_s'] / 1e6:6.2f} M rays/s ({e['rays_per_cpu_s'] / 1e6:5.2f} M/CPU-s)"
                         for nt, e in entry.items() if nt.isdigit())
        err = entry.get("abs_error_vs_exact_m")
        extra = "" if err is None else (" (identical to exact)" if err["identical"] else
                                        f" (|err| mean {err['mean']:.3f} m, p99 {err['p99']:.3f} m)")
        print(f"  {method:6s} {line}{extra}")
    print(f"wrote {path}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

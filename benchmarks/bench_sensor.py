"""Sensor-model weight update time: one scan, N particles × B beams, per model.

Map: the procedural indoor map of ``bench_raycast.indoor_map`` (800 × 800 at 0.05 m), or ``--map MAP.yaml``
(ROS map_server format, e.g. one built from the Intel data).  A scan of 180 beams over 180° (max range 12 m)
is simulated from a pose in free space (exact ray casting, Gaussian noise σ = 3 cm, 10 % short readings as
from people); particles are either spread around that pose (``tracking``: σ = 0.5 m, 0.3 rad) or uniform over
free space (``global``).  Measured: ``BeamModel.log_likelihood`` (fused ray casting + likelihood, the whole
sensor part of an MCL weight update) for the Blake–Zisserman and mixture beam models, and the likelihood
field model, median wall time over the repeats, and the CPU time (``time.process_time``, summed over
threads) with the load average: on this shared 2-core machine, ``cpu_ms / threads`` is what an unloaded
machine would take if the threads scale.

Usage::

    python benchmarks/bench_sensor.py [--particles 10000] [--beams 180] [--repeats 9] [--threads 2]
                                      [--map MAP.yaml] [--json out.json]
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

sys.path.insert(0, str(Path(__file__).resolve().parent))
sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from bench_raycast import free_poses, indoor_map  # noqa: E402


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--particles", type=int, default=10000)
    ap.add_argument("--beams", type=int, default=180)
    ap.add_argument("--max-range", type=float, default=12.0)
    ap.add_argument("--repeats", type=int, default=9)
    ap.add_argument("--threads", type=int, default=None, help="numba threads (default: all cores)")
    ap.add_argument("--map", default=None, help="map_server YAML instead of the procedural map")
    ap.add_argument("--json", default="benchmarks/results/bench_sensor.json")
    args = ap.parse_args(argv)

    from dyngrid.config import set_threads
    from dyngrid.grid.raycast import RayCaster
    from dyngrid.sensors.beam import BeamModel, BeamModelConfig
    from dyngrid.sensors.likelihood_field import LikelihoodFieldConfig, LikelihoodFieldModel

    threads = set_threads(args.threads)
    if args.map:
        from dyngrid.io.mapserver import load_map

        gridmap = load_map(args.map)
        map_name = str(args.map)
    else:
        gridmap = indoor_map()
        map_name = "procedural indoor 800x800 @ 0.05 m (bench_raycast.indoor_map)"
    rc = RayCaster(gridmap, threshold=0.6, max_range=args.max_range)
    rng = np.random.default_rng(0)
    true = free_poses(gridmap, 1, seed=3)[0]
    angles = np.linspace(-np.pi / 2, np.pi / 2, args.beams)
    z = rc.cast(true[None], angles)[0] + rng.normal(0.0, 0.03, args.beams)
    short = rng.random(args.beams) < 0.1
    z[short] *= rng.uniform(0.2, 0.9, short.sum())
    z = np.clip(z, 0.0, args.max_range)
    particles = {
        "tracking": true + rng.normal(0.0, 1.0, (args.particles, 3)) * [0.5, 0.5, 0.3],
        "global": free_poses(gridmap, args.particles, seed=4),
    }
    models = {
        "beam-bz": BeamModel(BeamModelConfig(robust="bz"), rc),
        "beam-mixture": BeamModel(BeamModelConfig(robust="mixture"), rc),
        "likelihood-field": LikelihoodFieldModel(LikelihoodFieldConfig(), rc),
    }
    result = {"benchmark": "sensor", "map": map_name, "particles": args.particles, "beams": args.beams,
              "max_range_m": args.max_range, "threads": threads, "repeats": args.repeats,
              "machine": {"platform": platform.platform()}, "results": {}}
    result["loadavg_before"] = os.getloadavg()
    for mname, model in models.items():
        model.log_likelihood(particles["tracking"][:2], z, angles)  # compile / load cache
        for pname, p in particles.items():
            times, cpu = [], []
            for _ in range(args.repeats):
                t0, c0 = time.perf_counter(), time.process_time()
                ll = model.log_likelihood(p, z, angles)
                times.append(time.perf_counter() - t0)
                cpu.append(time.process_time() - c0)
            result["results"][f"{mname}/{pname}"] = {
                "median_ms": 1e3 * float(np.median(times)), "min_ms": 1e3 * float(np.min(times)),
                "cpu_ms_median": 1e3 * float(np.median(cpu)),
                "cpu_ms_per_thread": 1e3 * float(np.median(cpu)) / threads,
                "times_ms": [1e3 * t for t in times], "best_particle_error_m":
                    float(np.hypot(*(p[np.argmax(ll), :2] - true[:2])))}
    set_threads(None)
    result["loadavg_after"] = os.getloadavg()
    path = Path(args.json)
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(result, indent=2))
    print(f"map: {map_name}; {args.particles} particles x {args.beams} beams, max range {args.max_range} m, "
          f"{threads} threads, median of {args.repeats}; load average {result['loadavg_before'][0]:.1f} -> "
          f"{result['loadavg_after'][0]:.1f}")
    for k, v in result["results"].items():
        print(f"  {k:28s} {v['median_ms']:8.1f} ms wall (min {v['min_ms']:.1f}), "
              f"CPU {v['cpu_ms_median']:.1f} ms = {v['cpu_ms_per_thread']:.1f} ms per thread")
    print(f"wrote {path}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

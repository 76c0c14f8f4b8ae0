"""``dyngrid bench {raycast,filter,resample}``: quick performance figures from library code (JSON + summary)."""

from __future__ import annotations

import argparse

HELP = "benchmarks: ray casting, one MCL update vs Nav2 AMCL, resampling"

DESCRIPTION = """\
raycast   rays per second of dyngrid's exact ray caster (Amanatides-Woo with free-space jumps), poses uniform
          over free cells, 180 beams over 180 deg, 12 m max range; on --map MAP.yaml or, by default, a
          procedural 30 m x 30 m office floor plan at 0.05 m (600 x 600 cells). (The raycast benchmark of
          record is benchmarks/bench_raycast.py on its 800 x 800 indoor map.)
filter    wall time of one MCL update (odometry motion sampling, Blake-Zisserman beam model with fused ray
          casting, log-space normalisation, N_eff test, low-variance resampling, mean/covariance) at
          --particles x --beams, median over --scans consecutive real scans; in the same run the Nav2 AMCL
          core (PyPI 'amcl', optional) on the same map, scans, odometry, initial Gaussian, particles and
          beams. Map: the Intel lab map built from intel-corrected.log.gz at 0.05 m and the raw intel.clf.bz2
          scans when the shared data is found ($DYNGRID_DATA or ../shared/data), else the procedural office
          map with simulated scans.
resample  median time of systematic (low-variance) resampling against N and the log-log slope (1 = O(N)).
"""


def add_parser(subparsers) -> None:
    p = subparsers.add_parser("bench", help=HELP, description=DESCRIPTION,
                              formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("what", choices=("raycast", "filter", "resample"))
    p.add_argument("--json", nargs="?", const="-", default=None, metavar="FILE",
                   help="write the full result as JSON to FILE (no FILE: to standard output)")
    p.add_argument("--particles", type=int, default=None, help="raycast: 2000; filter: 10000")
    p.add_argument("--beams", type=int, default=180)
    p.add_argument("--scans", type=int, default=12, help="filter: scans timed (default 12)")
    p.add_argument("--repeats", type=int, default=5)
    p.add_argument("--threads", type=int, default=None, help="numba threads (default all cores)")
    p.add_argument("--map", default=None, help="raycast: map_server YAML to cast on")
    p.add_argument("--no-amcl", action="store_true", help="filter: skip the Nav2 AMCL comparison")
    p.add_argument("--synthetic", action="store_true",
                   help="filter: use the procedural office map even when the Intel data is present")
    p.add_argument("--seed", type=int, default=0)
    p.set_defaults(func=run)


def run(args) -> int:
    import json
    import sys

    from dyngrid.errors import OptionError
    from dyngrid.pf import bench

    from dyngrid.cli.options import integer, seed
    from dyngrid.io.mapserver import map_inputs
    from dyngrid.io.outputs import JSON, Output, check_outputs, write_json
    from dyngrid.limits import MAX_BEAMS, MAX_PARTICLES

    integer(args.particles, "--particles", 1, MAX_PARTICLES, " (dyngrid.limits.MAX_PARTICLES)")
    integer(args.beams, "--beams", 1, MAX_BEAMS, " (dyngrid.limits.MAX_BEAMS)")
    integer(args.scans, "--scans", 1)
    integer(args.repeats, "--repeats", 1)
    integer(args.threads, "--threads", 1)
    seed(args.seed)
    check_outputs([Output("--json", None if args.json == "-" else args.json, JSON)], map_inputs("--map", args.map))
    if args.what == "raycast":
        gm = None
        if args.map:
            from dyngrid.io.mapserver import load_map

            gm = load_map(args.map)
        res = bench.bench_raycast(gm, particles=args.particles or 2000, beams=args.beams,
                                  repeats=args.repeats, threads=args.threads, seed=args.seed)
        lines = [f"raycast on {res['map']} {res['shape'][1]}x{res['shape'][0]} @ {res['resolution_m']} m: "
                 f"{res['particles']} poses x {res['beams']} beams, max range {res['max_range_m']} m, "
                 f"{res['threads']} threads: {res['rays_per_s'] / 1e6:.2f} M rays/s "
                 f"(load average {res['loadavg'][0]:.1f})"]
    elif args.what == "filter":
        res = bench.bench_filter(particles=args.particles or 10000, beams=args.beams, scans=args.scans,
                                 seed=args.seed, with_amcl=not args.no_amcl, threads=args.threads,
                                 data_dir=None if args.synthetic else "auto")
        d = res["dyngrid"]
        lines = [f"filter: {res['scenario']}",
                 f"  {res['particles']} particles x {res['beams']} beams, {res['scans_timed']} updates, "
                 f"{res['threads']} threads, load average {res['loadavg'][0]:.1f}",
                 f"  dyngrid MCL update: median {d['update_ms_median']:.1f} ms wall, {d['update_cpu_ms_median']:.1f} ms CPU"
                 "  (parts, wall: "
                 + ", ".join(f"{k} {v:.1f}" for k, v in d["parts_ms"].items()) + " ms)"]
        a = res.get("amcl", {})
        if "update_ms_median" in a:
            lines.append(f"  Nav2 AMCL ({a['package']}) update: median {a['update_ms_median']:.1f} ms wall, "
                         f"{a['update_cpu_ms_median']:.1f} ms CPU  -> dyngrid {res['speedup_median']:.1f}x faster "
                         f"(wall), {res['speedup_cpu_median']:.1f}x (CPU)")
        elif "error" in a:
            lines.append(f"  Nav2 AMCL: {a['error']}")
    else:
        res = bench.bench_resample(repeats=args.repeats, seed=args.seed)
        lines = [f"systematic resampling, median of {args.repeats}:"]
        lines += [f"  N = {r['n']:>8d}: wall {r['ms_median']:8.3f} ms (with input checks); kernel CPU "
                  f"{r['kernel_cpu_ms_median']:8.3f} ms ({r['kernel_cpu_ns_per_particle']:.1f} ns/particle)"
                  for r in res["rows"]]
        lines.append(f"  log-log slope for N >= 10000: kernel CPU time {res['loglog_slope_kernel_cpu_n_ge_10000']:.2f}, "
                     f"wall {res['loglog_slope_wall_n_ge_10000']:.2f} (1 = O(N))")
    if args.json == "-":
        json.dump(res, sys.stdout, indent=2, default=float)
        print()
        print("\n".join(lines), file=sys.stderr)
    else:
        print("\n".join(lines))
        if args.json:
            write_json(args.json, res, indent=2, default=float)
            print(f"wrote {args.json}")
    return 0

"""``dyngrid slam LOG --method {graph,rbpf} --out TRAJ.tum``: SLAM over a CARMEN log."""

from __future__ import annotations

from dyngrid.cli.bagopts import add_bag_arguments


def add_parser(subparsers):
    p = subparsers.add_parser(
        "slam", help="graph SLAM (SCGP loop closing) or RBPF grid SLAM over a CARMEN log",
        description="SLAM over a CARMEN log with raw odometry. graph: correlative scan matching (Olson 2009), "
                    "loop closures verified by single-cluster spectral partitioning, sparse LM back end. "
                    "rbpf: GMapping-style Rao-Blackwellized particle filter with scan-matched proposal. "
                    "Writes the robot pose of every scan as a TUM trajectory.")
    p.add_argument("log", help="CARMEN log (.log, .gz, .bz2) or ROS bag (.bag, ROS 2 bag directory, .db3, .mcap)")
    p.add_argument("--method", choices=("graph", "rbpf"), default="graph", help="SLAM method (default graph)")
    p.add_argument("--out", required=True, help="output trajectory (TUM: t x y z qx qy qz qw)")
    p.add_argument("--corrected-log", default=None, help="write the log with the SLAM poses (CARMEN)")
    p.add_argument("--map-out", default=None, help="write an occupancy map (map_server YAML + PGM)")
    p.add_argument("--map-resolution", type=float, default=0.05, help="cell size of --map-out [m]")
    p.add_argument("--png", default=None, help="picture of the map and trajectory (PNG)")
    p.add_argument("--stats", default=None, help="write counts, timings and options as JSON")
    p.add_argument("--report", default=None,
                   help="graph: write the consistency report as JSON (loop closures accepted by SCGP and "
                        "switched off by the robust back end, residual per edge, odometry check, laser geometry)")
    p.add_argument("--max-scans", type=int, default=None, help="use only the first N scans")
    p.add_argument("--particles", type=int, default=30, help="rbpf: number of particles (default 30)")
    p.add_argument("--seed", type=int, default=0, help="rbpf: random seed (default 0)")
    p.add_argument("--no-refine", action="store_true", help="graph: skip the final re-matching on the map")
    p.add_argument("--fov", type=float, default=None, metavar="DEG",
                   help="the laser's field of view [deg], beams centred on its axis (default: the log's angles; "
                        "for FLASER, which has none, PARAM laser_front_laser_fov/resolution, else the fan the "
                        "scans line up over, 180 or 360 degrees, ...)")
    p.add_argument("--lenient", action="store_true", help="skip (and count) malformed log lines")
    add_bag_arguments(p)
    p.set_defaults(func=run)
    return p


def run(args) -> int:
    """Check the options and the outputs, run :func:`dyngrid.slam.job.run_slam` and print its summary."""
    import sys

    from dyngrid.cli.bagopts import bag_topics
    from dyngrid.cli.options import integer, real, seed
    from dyngrid.errors import OptionError
    from dyngrid.io.outputs import CARMEN, JSON, PNG, TUM, Output, check_outputs, map_outputs
    from dyngrid.limits import MAX_PARTICLES
    from dyngrid.slam.job import SlamJob, run_slam

    if args.max_scans is not None and args.max_scans < 2:
        raise OptionError("--max-scans must be at least 2")
    integer(args.particles, "--particles", 1, MAX_PARTICLES, " (dyngrid.limits.MAX_PARTICLES)")
    seed(args.seed)
    real(args.map_resolution, "--map-resolution", 0.0, open_lo=True)
    if args.fov is not None:
        real(args.fov, "--fov", 0.0, 360.0, open_lo=True)
    check_outputs([Output("--out", args.out, TUM), Output("--corrected-log", args.corrected_log, CARMEN),
                   *map_outputs("--map-out", args.map_out), Output("--png", args.png, PNG),
                   Output("--stats", args.stats, JSON), Output("--report", args.report, JSON)],
                  [("LOG", args.log)])
    if args.report and args.method != "graph":
        raise OptionError("--report is for --method graph")
    job = SlamJob(log=args.log, out=args.out, method=args.method, corrected_log=args.corrected_log,
                  map_out=args.map_out, map_resolution=args.map_resolution, png=args.png, stats=args.stats,
                  report=args.report, max_scans=args.max_scans, particles=args.particles, seed=args.seed,
                  refine=not args.no_refine, fov=args.fov, lenient=args.lenient, topics=bag_topics(args))
    record = run_slam(job)
    stats = record["stats"]
    if args.method == "graph":
        stats_line = (f"nodes {stats['nodes']}, hypotheses {stats['hypotheses']}, accepted {stats['accepted']}, "
                      f"rejected {stats['rejected']}, switched off after optimisation {stats['switched_off']}")
    else:
        stats_line = f"updates {stats['updates']}, resamplings {stats['resamplings']}"
    print(f"dyngrid slam: {stats_line}; {stats['t_wall']:.1f} s; wrote {args.out}", file=sys.stderr)
    return 0

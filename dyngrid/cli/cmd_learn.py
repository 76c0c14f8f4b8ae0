"""``dyngrid learn``: learn a dynamic occupancy grid (per-cell HMM rates) from sessions with corrected poses."""

from __future__ import annotations

from dyngrid.cli.bagopts import add_bag_arguments


def add_parser(subparsers):
    p = subparsers.add_parser(
        "learn", help="learn a dynamic occupancy grid (per-cell HMM) from sessions of one place",
        description="Ray trace every scan of every session from its corrected pose (TRUEPOS or a corrected "
                    "log), then learn each cell's entry and exit rates [1/s] by Baum-Welch EM (exact, "
                    "continuous time) or by counting state changes between sessions. Writes a .npz "
                    "(see dyngrid.hmm.dynamic_grid).")
    p.add_argument("logs", nargs="+", metavar="LOG",
                   help="CARMEN logs or ROS bags of the sessions, or a directory with a manifest.json "
                        "(simulated day)")
    p.add_argument("--map", required=True, help="static map YAML: gives the grid (and the prior of unseen cells)")
    p.add_argument("--out", required=True, help="output .npz")
    p.add_argument("--method", default="em", choices=("em", "count"), help="estimator of the rates (default em)")
    p.add_argument("--model", default="hmm", choices=("hmm", "periodic"),
                   help="cell model: hmm, the homogeneous two-state HMM (default); periodic, also FreMEn's "
                        "time-of-day/day-of-week model p(t) = p0 + sum a_k cos(w_k t - phi_k) per cell, "
                        "periods of a week and its harmonics (a day, 12 h, ...), stored with the rates "
                        "(docs/lifelong.md)")
    p.add_argument("--components", type=int, default=None,
                   help="periodic: most components per cell (default 3)")
    p.add_argument("--min-cycles", type=float, default=None,
                   help="periodic: a period is a candidate for a cell only if its sessions span this many "
                        "periods (default 1)")
    p.add_argument("--exclude", action="append", default=[], metavar="LOG",
                   help="leave this session out (path, file name or session name; repeatable)")
    p.add_argument("--poses", default="auto", choices=("auto", "true", "pose"),
                   help="auto: TRUEPOS when present, else the log's poses if they differ from odometry")
    p.add_argument("--h-o", type=float, default=0.9, help="P(hit | occupied) (default 0.9)")
    p.add_argument("--h-f", type=float, default=0.1, help="P(hit | free) (default 0.1)")
    p.add_argument("--prior-rate", type=float, default=1.0 / 86400.0,
                   help="prior mean of both rates [1/s] (default 1/86400: one change a day)")
    p.add_argument("--prior-time", type=float, default=60.0, help="prior strength, pseudo-seconds (default 60)")
    p.add_argument("--learn-observation", action="store_true",
                   help="EM: also learn each cell's P(hit|occ), P(hit|free) (stored as hit_occupied, hit_free)")
    p.add_argument("--unobserved", type=float, default=None,
                   help="belief of never-observed cells (default: the static map's, else 0.5)")
    p.add_argument("--max-range", type=float, default=None, help="no-return threshold [m] (default: the laser's)")
    p.add_argument("--miss-range", type=float, default=0.0,
                   help="metres of misses a no-return beam gives (default 0: dropouts are not free space)")
    p.add_argument("--png", default=None, help="also draw the result (as 'dyngrid show') to this PNG")
    add_bag_arguments(p)
    p.set_defaults(func=run)
    return p


def run(args) -> int:
    """Check the options, build the learner's typed options and the :class:`~dyngrid.hmm.learn_job.LearnJob`,
    check the outputs, run :func:`dyngrid.hmm.learn_job.learn_logs` and print its summary."""
    from dyngrid.cli.bagopts import bag_topics
    from dyngrid.cli.options import real
    from dyngrid.errors import OptionError
    from dyngrid.hmm.learn import LearnOptions
    from dyngrid.hmm.learn_job import LearnJob, expand_logs, learn_logs
    from dyngrid.io.mapserver import map_inputs
    from dyngrid.io.outputs import NPZ, PNG, Output, check_outputs

    opt = LearnOptions(method=args.method, h_o=args.h_o, h_f=args.h_f, prior_rate=args.prior_rate,
                       prior_time=args.prior_time, unobserved_occupancy=args.unobserved,
                       learn_observation=args.learn_observation)
    popt = None
    if args.model == "periodic":
        from dyngrid.hmm.periodic import PeriodicOptions

        popt = PeriodicOptions(components=3 if args.components is None else args.components,
                               min_cycles=1.0 if args.min_cycles is None else args.min_cycles, h_o=args.h_o,
                               h_f=args.h_f)
    elif args.components is not None or args.min_cycles is not None:
        raise OptionError("--components and --min-cycles belong to the periodic model: add --model periodic")
    real(args.max_range, "--max-range", 0.0, open_lo=True)
    real(args.miss_range, "--miss-range", 0.0)
    paths = expand_logs(args.logs)
    check_outputs([Output("--out", args.out, NPZ), Output("--png", args.png, PNG)],
                  [*map_inputs("--map", args.map), *((f"LOG {p}", p) for p in paths),
                   *((f"LOG {a}", a) for a in args.logs)])
    job = LearnJob(logs=tuple(args.logs), map=args.map, out=args.out, options=opt, periodic=popt, png=args.png,
                   exclude=tuple(args.exclude), poses=args.poses, max_range=args.max_range,
                   miss_range=args.miss_range)
    s = learn_logs(job, topics_for=lambda keep: bag_topics(args, keep))
    it_txt = (f", EM iterations median {s['iterations_median']} max {s['iterations_max']}"
              if args.method == "em" else "")
    print(f"{args.out}: {s['sessions']} sessions, {s['scans']} scans, {s['records']} records, "
          f"{s['observed']} of {s['cells']} cells observed, {s['dynamic']} dynamic{it_txt}; read {s['read_s']:.1f} s, "
          f"traced {s['trace_s']:.1f} s, learned ({args.method}) {s['learn_s']:.1f} s")
    bpc = s["bytes_per_cell"]
    if popt is None:
        print(f"model hmm: {bpc['hmm']:.0f} bytes/cell (entry rate, exit rate, belief at the end: float64)")
    else:
        hist = ", ".join(f"{k}: {n}" for k, n in enumerate(s["components_used"]))
        print(f"model periodic: {bpc['periodic']:.0f} bytes/cell (p0 and {s['components']} components of "
              f"amplitude, phase, period), with the HMM rates {bpc['periodic'] + bpc['hmm']:.0f} bytes/cell; "
              f"observed cells by components used: {hist}; fitted {s['fit_s']:.1f} s")
    return 0

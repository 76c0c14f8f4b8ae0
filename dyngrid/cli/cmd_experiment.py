"""``dyngrid experiment``: the experiments of Tipaldi et al. 2013 (Sec. 6) on a day of sessions, resumable."""

from __future__ import annotations

import argparse

from dyngrid.config import (MAX_RANGE_POLICIES, RBPF_MAX_RANGE_POLICIES, RBPF_STATIC_SOURCES, RBPF_WEIGHT_BEAM_PICKS,
                             RBPF_WEIGHTS)

HELP = "run the paper's experiments (global, tracking, rejection, experience, memory) on a day of sessions"

DESCRIPTION = """\
Run the localization experiments of Tipaldi, Meyer-Delius & Burgard (IJRR 2013, Sec. 6) on a day directory
(a manifest.json with sessions, as written by 'dyngrid simulate parking-lot'), write one row per run to
OUT/<experiment>/runs.csv as each run finishes, and the tables and figures in the paper's layout to OUT/.

  global      Table 1, Fig. 7: MCL-GT, RBPF-HMM, MCL-S; 10,000 particles, random start
  tracking    Table 2, Fig. 9: MCL-GT, RBPF-HMM, MCL-S, MCL-TM; 500 particles, N(true pose, diag(1,1,0.5))
  rejection   Fig. 12: Static + Rejection, Static + Robust, MCL-S, RBPF-HMM in the tracking setting
  experience  Fig. 13: experience maps (one MCL per other session) and RBPF-HMM on the tracking runs
  memory      RBPF-HMM local maps at 10,000 and 500 particles against a full grid per particle
  slam        Sec. 6.1, Figs. 5-6: graph SLAM (SCGP) and RBPF SLAM on the day joined into one run, and the
              standard vs the dynamic occupancy grid at 9 am and 6 pm against the truth (OUT/slam/);
              --methods graph,rbpf picks the SLAM methods, --particles the RBPF's (default 30)
  all         all six, then the report;  report: only rewrite the report from the rows there are

Maps and leave-one-out dynamic grids are built once under OUT/cache. An interrupted experiment started again
with the same command skips its finished runs; --runs may be raised later to add runs.
"""

CHOICES = ("global", "tracking", "rejection", "experience", "memory", "slam", "all", "report")


def _list(text):
    return tuple(p for p in text.replace(" ", "").split(",") if p)


def add_parser(subparsers) -> None:
    p = subparsers.add_parser("experiment", help=HELP, description=DESCRIPTION,
                              formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("which", choices=CHOICES, help="experiment to run")
    p.add_argument("--data", help="day directory with manifest.json (not needed for 'report')")
    p.add_argument("--out", required=True, metavar="RESULTS", help="results directory")
    p.add_argument("--runs", type=int, default=None, help="runs per session (default 100; memory 3)")
    p.add_argument("--methods", type=_list, default=None, metavar="M1,M2",
                   help="methods (mcl-gt, mcl-s, mcl-tm, rbpf-hmm, rbpf-periodic, static-rejection, static-robust, "
                        "experience); rbpf-periodic (with --history earlier) is RBPF-HMM on the time-aware model "
                        "of the earlier sessions, started from its p(t) at the run's time; default: the paper's "
                        "for the experiment")
    p.add_argument("--particles", type=int, default=None,
                   help="particles in every mode (default 10,000 global, 500 tracking)")
    p.add_argument("--sessions", type=_list, default=None, metavar="S1,S2",
                   help="only these sessions (with --days a name may leave out the day: s03_0900 is dDD_s03_0900 "
                        "on each day)")
    p.add_argument("--days", default=None, metavar="D1-D2",
                   help="only the sessions of these days of a multi-day directory (dyngrid simulate --days N), "
                        "e.g. 3-7")
    p.add_argument("--experiences", dest="experience_sessions", choices=("all", "same-hour"), default=None,
                   help="with --history earlier: experience maps of every earlier session (default) or of the "
                        "earlier ones at the same time of day and the one right before")
    p.add_argument("--steps", type=int, default=None, help="filter updates per tracking run (default 100)")
    p.add_argument("--global-steps", type=int, default=None,
                   help="at most this many filter updates per global run (default 150)")
    p.add_argument("--beams", type=int, default=None, help="beams per scan, evenly spread (default all)")
    p.add_argument("--seed", type=int, default=None, help="base seed mixed into every run seed (default 0)")
    p.add_argument("--rbpf-prior", dest="prior", choices=("stationary", "map", "smoothed", "learned"), default=None,
                   help="RBPF-HMM's initial map: the learned stationary occupancy, the MCL-S map (the paper's "
                        "m0), the grid's smoothed belief at the session start given the other sessions (default), "
                        "or the grid's belief at the end of the earlier sessions (the default with --history "
                        "earlier)")
    p.add_argument("--history", choices=("all", "earlier"), default=None,
                   help="the other sessions MCL-S, MCL-TM, RBPF-HMM and experience maps may use: all of them "
                        "(default, the paper's leave-one-out) or only the earlier ones (the lifelong setting; "
                        "the session that opens the day has none and is not run)")
    p.add_argument("--rbpf-dynamic", dest="dynamic_rule", choices=("flip", "changed"), default=None,
                   help="RBPF-HMM's dynamic cells: those that flip back and forth (the paper's) or every cell "
                        "that changed in the data (default)")
    p.add_argument("--rbpf-static", dest="static_source", choices=RBPF_STATIC_SOURCES, default=None,
                   help="RBPF-HMM's static obstacles: from the MCL-S map (default, the paper's m0), from the "
                        "leave-one-out dynamic grid where it has observations, or from the map of the empty "
                        "place (the manifest's static_map; every other cell the grid saw occupied is dynamic)")
    p.add_argument("--rbpf-weight", dest="weight", choices=RBPF_WEIGHTS, default=None,
                   help="RBPF-HMM's scan likelihood (default marginal; bz is the paper's; see dyngrid localize "
                        "--help)")
    p.add_argument("--rbpf-prior-clip", dest="prior_clip", type=float, default=None, metavar="C",
                   help="bound RBPF-HMM's initial beliefs of the dynamic cells to [C, 1 - C], 0 <= C < 0.5 "
                        "(default 0.02): how far the start trusts its prior")
    p.add_argument("--rbpf-weight-beams", dest="rbpf_weight_beams", type=int, default=None, metavar="N",
                   help="at most N beams, evenly spread, in RBPF-HMM's scan likelihood, in every run (default: "
                        "by the run's mode, 60 in tracking, 90 in global runs; 0: every beam); more cost more "
                        "time (docs/experiments.md)")
    p.add_argument("--rbpf-weight-beam-pick", dest="rbpf_weight_beam_pick", choices=RBPF_WEIGHT_BEAM_PICKS,
                   default=None,
                   help="RBPF-HMM's weight beams evenly spread (even) or topped up with returned readings to N "
                        "returned ones (top-up), in every run (default: by the run's mode, top-up in tracking, "
                        "even in global runs)")
    p.add_argument("--likelihood-scale", type=float, default=None, metavar="S",
                   help="temper every method's scan likelihood to p^S, 0 < S <= 1 (default 1: the paper's)")
    p.add_argument("--max-range", choices=MAX_RANGE_POLICIES, default=None, dest="max_range_policy",
                   help="the MCL methods' no-return readings: compare them with the expected range (default, "
                        "the beam model of the paper's baselines) or leave them out of the scan likelihood")
    p.add_argument("--rbpf-max-range", choices=RBPF_MAX_RANGE_POLICIES, default=None, dest="rbpf_max_range_policy",
                   help="RBPF-HMM's no-return readings in every run: leave them out of its weight, compare them "
                        "with the expected range, or compare them with their score floored at 0.05 (default: "
                        "floor in tracking, compare in global runs); it clears its local maps with them either "
                        "way")
    p.add_argument("--miss-range", type=float, default=None, metavar="M",
                   help="metres of free space a no-return reading gives in the prepared maps and the dynamic "
                        "grids' records (default 0: none, as dyngrid map/learn; outdoors, where no-return beams "
                        "cross open space, the laser's range)")
    p.add_argument("--learn", choices=("em", "count"), default=None,
                   help="estimator of the leave-one-out dynamic grids (default em)")
    g = p.add_mutually_exclusive_group()
    g.add_argument("--workers", type=int, default=None, help="local processes (default: number of cores)")
    g.add_argument("--scheduler", default=None, metavar="ADDRESS",
                   help="Dask scheduler, e.g. tcp://10.0.0.1:8786 (workers need the day and OUT/cache at "
                        "the same paths)")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    p.add_argument("--no-report", action="store_true", help="do not rewrite the report afterwards")
    p.add_argument("--no-reuse", action="store_true",
                   help="recompute runs that another experiment in OUT already has with the same settings "
                        "(by default their rows are copied: tracking, rejection, experience and memory share "
                        "tracking runs)")
    p.add_argument("--reuse-from", type=_list, default=(), metavar="DIR1,DIR2",
                   help="also copy rows from these results directories where a row's method ran with the same "
                        "settings (each DIR/cache must be OUT/cache, e.g. a symbolic link to it)")
    p.set_defaults(func=run)


def run(args) -> int:
    from pathlib import Path

    from dyngrid.io.outputs import Output, check_outputs

    check_outputs([Output("--out", args.out, kind="dir")], [("--data", args.data)])
    if args.which == "report" and not Path(args.out).is_dir():
        return _run(args)  # the error names the missing directory; nothing to lock
    from dyngrid.experiments.lock import results_lock

    with results_lock(args.out):  # one writer per results directory
        return _run(args)


def _run(args) -> int:
    from dyngrid.cli.options import integer, real, seed
    from dyngrid.errors import OptionError
    from dyngrid.experiments.plan import run_experiments
    from dyngrid.limits import MAX_BEAMS, MAX_COORDINATE_M, MAX_PARTICLES

    seed(args.seed)
    integer(args.particles, "--particles", 1, MAX_PARTICLES, " (dyngrid.limits.MAX_PARTICLES)")
    integer(args.beams, "--beams", 1, MAX_BEAMS, " (dyngrid.limits.MAX_BEAMS)")
    integer(args.rbpf_weight_beams, "--rbpf-weight-beams", 0, MAX_BEAMS, " (dyngrid.limits.MAX_BEAMS)")
    integer(args.steps, "--steps", 1)
    integer(args.global_steps, "--global-steps", 1)
    real(args.likelihood_scale, "--likelihood-scale", 0.0, 1.0, open_lo=True)
    real(args.prior_clip, "--rbpf-prior-clip", 0.0)
    real(args.miss_range, "--miss-range", 0.0, MAX_COORDINATE_M)
    if args.prior_clip is not None and not args.prior_clip < 0.5:
        raise OptionError(f"--rbpf-prior-clip must be < 0.5, got {args.prior_clip:g}")
    if args.which != "report":
        if args.data is None:
            raise OptionError("--data DIR (the day directory) is required")
        if args.runs is not None and args.runs < 1:
            raise OptionError(f"--runs must be >= 1, got {args.runs}")
        if args.workers is not None and args.workers < 1:
            raise OptionError(f"--workers must be >= 1, got {args.workers}")
    overrides = {"runs": args.runs, "methods": args.methods, "sessions": args.sessions,
                 "particles_global": args.particles, "particles_tracking": args.particles,
                 "tracking_steps": args.steps, "global_steps": args.global_steps, "beams": args.beams,
                 "base_seed": args.seed, "learn_method": args.learn, "prior": args.prior,
                 "weight": args.weight, "dynamic_rule": args.dynamic_rule,
                 "static_source": args.static_source, "prior_clip": args.prior_clip,
                 "rbpf_weight_beams": args.rbpf_weight_beams, "rbpf_weight_beam_pick": args.rbpf_weight_beam_pick,
                 "likelihood_scale": args.likelihood_scale,
                 "max_range_policy": args.max_range_policy, "rbpf_max_range_policy": args.rbpf_max_range_policy,
                 "miss_range": args.miss_range,
                 "history": args.history, "experience_sessions": args.experience_sessions, "days": args.days}
    if args.which == "slam":  # --methods / --particles there are the SLAM comparison's
        overrides.update(slam_methods=args.methods, slam_particles=args.particles)
    command = ["dyngrid", *getattr(args, "argv", ["experiment", args.which])]
    run_experiments(args.which, args.data, args.out, overrides, workers=args.workers, scheduler=args.scheduler,
                    progress=not args.no_progress, command=command, reuse=not args.no_reuse,
                    reuse_from=args.reuse_from, report=not args.no_report)
    return 0

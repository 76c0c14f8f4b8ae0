"""``dyngrid localize``: MCL, its baselines and RBPF-HMM over a CARMEN log, writing a TUM trajectory and stats."""

from __future__ import annotations

import argparse

from dyngrid.cli.bagopts import add_bag_arguments
from dyngrid.cli.nav2opts import add_params_argument
from dyngrid.cli.options import numbers
from dyngrid.config import RBPF_MAX_RANGE_POLICIES, RBPF_STATIC_SOURCES, RBPF_WEIGHT_BEAM_PICKS, RBPF_WEIGHTS

HELP = "localize a CARMEN log on a map (RBPF-HMM, MCL and the baselines)"

DESCRIPTION = """\
Run a particle-filter localizer over LOG on MAP.yaml and write the estimated trajectory (TUM, one pose per
scan, ipc timestamps) and a statistics JSON (update times, convergence, and with a reference the errors).

Methods: mcl (MCL with the Blake-Zisserman beam model; MCL-S / MCL-GT are mcl on the static or the
ground-truth map), static-robust (the same on the empty-place map), static-rejection (only beams that are
not shorter than expected under the particle set; Fox et al. 1999's distance filter per scan),
rbpf-hmm (Tipaldi et al. 2013: MAP is the prior m0, --dynamic DYN.npz the learned dynamic grid; --map-out
writes the up-to-date map), mcl-tm (temporary maps, Meyer-Delius et al. 2010) and experience (Churchill &
Newman 2012: one MCL per map in --experiences DIR; lost when fewer than --min-experiences succeed).

Reference (--reference REF): a TUM file, a CARMEN log with TRUEPOS lines, or a CARMEN log with corrected
poses (e.g. intel-corrected.log.gz: joined on the raw log's logger timestamps). Without it, TRUEPOS lines
in LOG serve. Tracking without --init starts at the first scan that has a reference pose, from that pose.
"""


def add_parser(subparsers) -> None:
    p = subparsers.add_parser("localize", help=HELP, description=DESCRIPTION,
                              formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("log", help="CARMEN log (.log, .gz, .bz2) or ROS bag (.bag, ROS 2 bag directory, "
                                  ".db3, .mcap) with odometry and laser scans")
    p.add_argument("--map", required=True, help="ROS map_server YAML")
    p.add_argument("--method", default="mcl",
                   help="mcl, static-rejection, static-robust, rbpf-hmm, mcl-tm or experience (default mcl)")
    p.add_argument("--dynamic", default=None, metavar="DYN.npz",
                   help="rbpf-hmm: the dynamic grid learned with 'dyngrid learn' on MAP's grid")
    p.add_argument("--rbpf-weight", "--weight", dest="weight", choices=RBPF_WEIGHTS, default="marginal",
                   help="rbpf-hmm: Blake-Zisserman on ray-cast ranges (bz, the paper's), the exact "
                        "hit/miss marginal likelihood, Blake-Zisserman marginalised over the cells' beliefs "
                        "(marginal, the default), that with each run of dynamic cells on a beam one object, there or "
                        "not (objects), or with each patch of dynamic cells one object for all the beams "
                        "that meet it (joint)")
    p.add_argument("--rbpf-prior", "--prior", dest="prior", choices=("stationary", "map", "learned"), default="stationary",
                   help="rbpf-hmm: initial belief of the dynamic cells: the learned stationary occupancy "
                        "(default), MAP (the paper's m0), or the grid's belief at the end of its data moved "
                        "forward to the first scan (learned: for a grid learned on earlier logs of the place)")
    p.add_argument("--rbpf-prior-clip", "--prior-clip", dest="prior_clip", type=float, default=0.02, metavar="C",
                   help="rbpf-hmm: bound the initial beliefs of the dynamic cells to [C, 1 - C], 0 <= C < 0.5 "
                        "(default 0.02): how far the start trusts its prior")
    p.add_argument("--rbpf-weight-beams", dest="weight_beams", type=int, default=None, metavar="N",
                   help="rbpf-hmm: at most N beams, evenly spread, in the scan likelihood (default 60 in "
                        "tracking, AMCL's max_beams and the map update's, 90 with --mode global; 0: every "
                        "beam); more cost more time (docs/experiments.md)")
    p.add_argument("--rbpf-weight-beam-pick", dest="weight_beam_pick", choices=RBPF_WEIGHT_BEAM_PICKS, default=None,
                   help="rbpf-hmm: the weight's beams evenly spread (even, the default with --mode global), or "
                        "those and as many other returned readings as make N returned ones (top-up, the "
                        "default in tracking: a scan that returns little still weighs what it saw)")
    p.add_argument("--rbpf-dynamic", "--dynamic-rule", dest="dynamic_rule", choices=("flip", "changed"), default="changed",
                   help="rbpf-hmm: dynamic cells are those that flip back and forth (the paper's) or every "
                        "cell that changed in the learning data (default: also a car that came and stayed)")
    p.add_argument("--rbpf-static", "--static-cells", dest="static_source", choices=RBPF_STATIC_SOURCES, default="map",
                   help="rbpf-hmm: static obstacles from MAP (default, the paper's m0), from the dynamic grid's "
                        "stationary occupancy where it has observations (learned; MAP only where it has none), "
                        "or from the map of the empty place given by --static-map (place; every other cell "
                        "the grid saw occupied is then dynamic)")
    p.add_argument("--static-map", default=None, metavar="PLACE.yaml",
                   help="rbpf-hmm --static-cells place: map_server map of the empty place, on MAP's grid")
    p.add_argument("--map-out", default=None, metavar="MAP.yaml",
                   help="rbpf-hmm: write the up-to-date map (YAML + PGM, and a PNG beside it)")
    p.add_argument("--experiences", default=None, metavar="DIR",
                   help="experience: directory of map_server maps, one per earlier session")
    p.add_argument("--min-experiences", type=int, default=1, metavar="N",
                   help="experience: lost when fewer than N localizers succeed (default 1)")
    p.add_argument("--mode", choices=("tracking", "global"), default="tracking")
    p.add_argument("--particles", type=int, default=None,
                   help="particles (default 500 for tracking, 10000 for global localization)")
    p.add_argument("--beams", type=int, default=None,
                   help="beams per scan, evenly spread (default for mcl and static-*: 60, as Nav2's max_beams, "
                        "or all of a scan with fewer; for the others all; 0 = all)")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--init", default=None, metavar="X,Y,THETA", help="initial pose for tracking [m, m, rad]")
    p.add_argument("--init-cov", default=None, metavar="VX,VY,VTH",
                   help="diagonal of the initial covariance for tracking [m2, m2, rad2] (default Nav2's "
                        "0.25,0.25,(pi/12)^2 for mcl and static-*, the paper's 1,1,0.5 for the others)")
    p.add_argument("--reference", default=None, metavar="REF")
    p.add_argument("--out", required=True, metavar="TRAJ.tum")
    p.add_argument("--stats", required=True, metavar="STATS.json")
    p.add_argument("--alphas", default="0.2,0.2,0.2,0.2", metavar="A1,A2,A3,A4",
                   help="odometry motion noise alpha1..alpha4 (PR Table 5.6; default AMCL's 0.2)")
    p.add_argument("--update-min-d", type=float, default=0.1, help="update after this translation [m] (0.1)")
    p.add_argument("--update-min-a", type=float, default=0.1, help="... or this rotation [rad] (0.1); "
                   "both 0 = every scan")
    p.add_argument("--resample-ratio", type=float, default=0.5, help="resample when N_eff < ratio*N (0.5)")
    p.add_argument("--ess-target", type=float, default=None,
                   help="adaptive tempering: each scan's likelihood enters as p(z|x)^beta, the largest beta <= 1 "
                        "that keeps the conditional ESS >= this share of the particles (default for mcl and "
                        "static-*: 0.6 when the log moves at most 0.3 m between scans, else 0; 0 = off, plain MCL, "
                        "the default of the others)")
    p.add_argument("--motion-outliers", default=None, metavar="FRACTION,SCALE",
                   help="contaminated odometry noise: this fraction of the particles draw each step with SCALE "
                        "times the noise (default 0.2,10 for mcl and static-*; 0,1 = off, PR Table 5.6, the "
                        "default of the others)")
    p.add_argument("--direction-check", choices=("on", "off"), default=None,
                   help="check each step's direction of travel against the scans, for odometry that reads "
                        "reversing as driving forward (default on for mcl and static-*, off for the others)")
    p.add_argument("--estimate", choices=("cluster", "mean"), default=None,
                   help="reported pose: mean of the heaviest particle cluster (as AMCL; default for mcl and "
                        "static-*) or the weighted mean of all particles (default of the others)")
    p.add_argument("--kld-min-particles", type=int, default=None, metavar="N",
                   help="KLD-sampling (Fox 2003, AMCL's min_particles): adapt the particle count between this and "
                        "--kld-max-particles (default off: a fixed --particles)")
    p.add_argument("--kld-max-particles", type=int, default=None, metavar="N",
                   help="KLD-sampling: at most this many particles (AMCL's max_particles)")
    p.add_argument("--kld-err", type=float, default=0.05, help="KLD-sampling bound epsilon (AMCL's pf_err, 0.05)")
    p.add_argument("--kld-z", type=float, default=0.99, help="KLD-sampling quantile z (AMCL's pf_z, 0.99)")
    p.add_argument("--recovery", default=None, metavar="SLOW,FAST",
                   help="augmented MCL (PR Table 8.3, AMCL's recovery_alpha_slow/fast): inject uniform particles "
                        "when the short-term scan likelihood drops below the long-term one, e.g. 0.001,0.1 "
                        "(default off)")
    p.add_argument("--likelihood-scale", type=float, default=1.0,
                   help="temper the scan likelihood: p(z|x)^s, 0 < s <= 1 (default 1 = plain MCL)")
    p.add_argument("--sensor", choices=("bz", "likelihood-field"), default="bz",
                   help="scan model of mcl and static-robust: the Blake-Zisserman beam model on ray-cast ranges "
                        "(default, the paper's) or the likelihood field of PR Table 6.3 (Nav2's default model)")
    p.add_argument("--unknown-cells", choices=("occupied", "free"), default=None,
                   help="ray casting of the beam model: rays stop at unknown map cells (as AMCL; default for mcl "
                        "and static-*) or pass through them (default of the others)")
    p.add_argument("--lf-max-dist", type=float, default=2.0, metavar="M",
                   help="likelihood field: distances to the nearest obstacle are capped here [m] (Nav2's "
                        "laser_likelihood_max_dist, 2.0)")
    p.add_argument("--sigma", type=float, default=None, help="beam model sigma_hit [m] (default 0.2)")
    p.add_argument("--crossover", dest="d_c", type=float, default=None,
                   help="Blake-Zisserman crossover d_c [m] (the paper's 1 m)")
    p.add_argument("--max-range", type=float, default=None,
                   help="readings at or beyond this [m] are no-return (default: the log's)")
    p.add_argument("--max-range-policy", choices=RBPF_MAX_RANGE_POLICIES, default=None,
                   help="no-return readings in the method's scan likelihood: skip them, compare them with the "
                        "expected range, or (rbpf-hmm) compare them with their score floored at 0.05 (default "
                        "skip; rbpf-hmm: floor in tracking, compare in global localization; it clears its local "
                        "maps with them either way)")
    p.add_argument("--reject-prob", type=float, default=0.5,
                   help="static-rejection: reject beams short with probability above this (0.5)")
    p.add_argument("--reject-delta", type=float, default=None,
                   help="static-rejection: 'short' means z < expected - delta [m] (default 3 sigma)")
    p.add_argument("--start", type=int, default=None,
                   help="first scan to process (default 0; tracking without --init: the first with a reference)")
    p.add_argument("--stop", type=int, default=None, help="process scans up to this index only")
    p.add_argument("--lenient", action="store_true", help="skip (and count) malformed log lines")
    p.add_argument("--plot", default=None, metavar="PNG", help="also draw map, estimate and reference")
    p.add_argument("--progress", action="store_true", help="show a progress bar")
    add_bag_arguments(p)
    add_params_argument(p)
    p.set_defaults(func=run)


def run(args) -> int:
    """Parse and check the options, build the method's and the filter's typed options
    (:mod:`dyngrid.options`) and run :func:`dyngrid.localize.localize`."""
    from pathlib import Path

    from dyngrid.cli.bagopts import bag_topics
    from dyngrid.cli.nav2opts import resolve
    from dyngrid.cli.options import integer, real, seed
    from dyngrid.errors import OptionError
    from dyngrid.io.mapserver import map_inputs
    from dyngrid.io.outputs import JSON, PNG, TUM, Output, check_outputs, map_outputs
    from dyngrid.limits import MAX_BEAMS, MAX_COORDINATE_M, MAX_PARTICLES
    from dyngrid.localize import LocalizeJob, localize, localize_defaults
    from dyngrid.methods import get_method
    from dyngrid.options import filter_options, method_options

    get_method(args.method)  # unknown names fail before any file is read
    resolved = resolve(args)  # --params: a Nav2 AMCL file sets the options the command line did not give
    defaults = localize_defaults(args.method, args.mode)
    ess_auto = args.ess_target is None and defaults["ess_target"] is None  # set from the log once it is read
    beams_defaulted = args.beams is None and defaults["beams"] is not None
    for name in ("particles", "estimate", "beams", "max_range_policy", "weight_beams", "weight_beam_pick"):
        if getattr(args, name) is None:
            setattr(args, name, defaults[name])
    if args.init_cov is None:
        args.init_cov = ",".join(repr(v) for v in defaults["init_cov"])
    if args.motion_outliers is None:
        args.motion_outliers = "{},{}".format(*defaults["motion_outliers"])
    if args.ess_target is None:
        from dyngrid.pf.defaults import ESS_TARGET

        args.ess_target = ESS_TARGET if ess_auto else defaults["ess_target"]
    integer(args.particles, "--particles", 1, MAX_PARTICLES, " (dyngrid.limits.MAX_PARTICLES)")
    integer(args.beams, "--beams", 0, MAX_BEAMS, " (dyngrid.limits.MAX_BEAMS)")
    integer(args.weight_beams, "--rbpf-weight-beams", 0, MAX_BEAMS, " (dyngrid.limits.MAX_BEAMS)")
    real(args.ess_target, "--ess-target", 0.0, 1.0)
    real(args.lf_max_dist, "--lf-max-dist", 0.0, MAX_COORDINATE_M, open_lo=True)
    if args.ess_target >= 1.0:
        raise OptionError(f"--ess-target must be < 1, got {args.ess_target}")
    seed(args.seed)
    integer(args.min_experiences, "--min-experiences", 0)
    for name in ("update_min_d", "update_min_a"):
        real(getattr(args, name), "--" + name.replace("_", "-"), 0.0)
    real(args.resample_ratio, "--resample-ratio", 0.0, 1.0)
    for name, flag in (("sigma", "--sigma"), ("d_c", "--crossover"), ("max_range", "--max-range")):
        real(getattr(args, name), flag, 0.0, MAX_COORDINATE_M, open_lo=True)  # lengths [m]
    real(args.likelihood_scale, "--likelihood-scale", 0.0, 1.0, open_lo=True)
    real(args.prior_clip, "--prior-clip", 0.0)
    real(args.reject_prob, "--reject-prob", 0.0, 1.0)
    real(args.reject_delta, "--reject-delta", 0.0)
    values = dict(vars(args))
    values.update(init_cov=numbers(args.init_cov, "--init-cov"), alphas=numbers(args.alphas, "--alphas", 4),
                  motion_outliers=numbers(args.motion_outliers, "--motion-outliers", 2),
                  direction_check=(defaults["direction_check"] if args.direction_check is None
                                   else args.direction_check == "on"),
                  recovery=None if args.recovery is None else numbers(args.recovery, "--recovery", 2),
                  beam_model=resolved.sensor_options, lf_model=resolved.lf_options, max_range=None,
                  unknown_occupied=(defaults["unknown_occupied"] if args.unknown_cells is None
                                    else args.unknown_cells == "occupied"))
    config, motion = filter_options(args.method, values)  # checks KLD-sampling against the method
    options = method_options(args.method, values)
    outputs = [Output("--out", args.out, TUM), Output("--stats", args.stats, JSON),
               *map_outputs("--map-out", args.map_out), Output("--plot", args.plot, PNG)]
    if args.map_out is not None:
        outputs.append(Output("--map-out (its picture)", Path(args.map_out).with_suffix(".png"), PNG))
    check_outputs(outputs, [("LOG", args.log), *map_inputs("--map", args.map), ("--dynamic", args.dynamic),
                            *map_inputs("--static-map", args.static_map), ("--reference", args.reference),
                            ("--experiences", args.experiences)])
    job = LocalizeJob(log=args.log, map=args.map, method=args.method, options=options, config=config,
                      motion=motion, out=args.out, stats=args.stats, mode=args.mode, seed=args.seed,
                      init=None if args.init is None else tuple(numbers(args.init, "--init")),
                      start=args.start, stop=args.stop, beams=args.beams,
                      beams_fallback=beams_defaulted or "beams" in resolved.from_file, ess_auto=ess_auto,
                      reference=args.reference, lenient=args.lenient, max_range=args.max_range,
                      topics=bag_topics(args), map_out=args.map_out, plot=args.plot, progress=args.progress)

    def record(effective):  # STATS.json records the values the run used
        args.ess_target = effective["ess_target"]
        if effective["beams"] != (args.beams or 0):
            args.beams = effective["beams"]
        return resolved.record(args)

    stats = localize(job, adapt_log=lambda log: resolved.adapt_log(log, args), record=record)
    summary = [f"{stats['updates']} updates", f"median {stats['update_ms_median']:.1f} ms/update"]
    if args.mode == "global":
        summary.append("converged" if stats["converged"] else "not converged")
    if stats.get("rmse_m") is not None:
        summary.append(f"RMSE {stats['rmse_m']:.3f} m")
    if "success" in stats:
        summary.append("success" if stats["success"] else "FAILURE")
    print(f"{args.out}: " + ", ".join(summary))
    return 0

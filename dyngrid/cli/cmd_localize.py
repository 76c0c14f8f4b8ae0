"""``dyngrid localize``: MCL, its baselines and RBPF-HMM over a CARMEN log, writing a TUM trajectory and stats."""

from __future__ import annotations

import argparse

from dyngrid.cli.bagopts import add_bag_arguments
from dyngrid.cli.nav2opts import add_params_argument
from dyngrid.cli.options import numbers
from dyngrid.config import MAX_RANGE_POLICIES, RBPF_STATIC_SOURCES, RBPF_WEIGHTS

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


def _recovery(text):
    """``--recovery SLOW,FAST`` as MCLConfig fields (empty when not given)."""
    if text is None:
        return {}
    slow, fast = numbers(text, "--recovery", 2)
    return {"recovery_alpha_slow": slow, "recovery_alpha_fast": fast}


KLD_METHODS = ("mcl", "static-robust", "static-rejection")
def _auto_ess(args, log, config):
    """The default --ess-target from the log (:func:`dyngrid.pf.defaults.ess_target_for`); returns
    (config, note), the note None when --ess-target was given."""
    import dataclasses

    from dyngrid.pf.defaults import SPARSE_STEP_M, ess_target_for, median_step

    if not getattr(args, "ess_auto", False):
        return config, None
    step = median_step(log.odom)
    ess = ess_target_for(log.odom)
    args.ess_target = ess
    return (dataclasses.replace(config, ess_target=ess),
            f"auto: median odometry step {step:.3f} m between scans {'<=' if ess else '>'} {SPARSE_STEP_M} m")


def _field_sensor(args, gridmap, log, resolved):
    """The likelihood field model for ``--sensor likelihood-field`` (None: the method's own model)."""
    if args.sensor != "likelihood-field":
        return None
    from dyngrid.errors import OptionError

    if args.method not in ("mcl", "static-robust"):
        raise OptionError(f"--sensor likelihood-field works with mcl and static-robust, not {args.method}")
    from dyngrid.pf.defaults import likelihood_field_model
    from dyngrid.sensors.likelihood_field import LikelihoodFieldConfig

    cfg = LikelihoodFieldConfig(**resolved.lf_options, sigma_hit=0.2 if args.sigma is None else args.sigma,
                                max_dist=args.lf_max_dist, max_range_policy=args.max_range_policy)
    return likelihood_field_model(gridmap, log.laser.max_range, cfg)
#: methods that take the real-log defaults of dyngrid.pf.defaults; the others keep Table 8.2 and the paper's
REAL_LOG_METHODS = KLD_METHODS


def _method_defaults(args, d) -> None:
    """Fill the options left at None: :mod:`dyngrid.pf.defaults` for the MCL methods, the textbook and the
    paper's values (no tempering, Gaussian odometry noise, the mean, all beams, covariance 1, 1, 0.5) for the
    lifelong methods, whose options were measured with those."""
    real = args.method in REAL_LOG_METHODS
    if args.particles is None:
        args.particles = d.PARTICLES_GLOBAL if args.mode == "global" else d.PARTICLES
    if args.init_cov is None:
        args.init_cov = ",".join(repr(v) for v in (d.INIT_COV if real else (1.0, 1.0, 0.5)))
    args.ess_auto = args.ess_target is None and real  # set from the log once it is read (_auto_ess)
    if args.ess_target is None:
        args.ess_target = d.ESS_TARGET if real else 0.0
    if args.motion_outliers is None:
        args.motion_outliers = f"{d.OUTLIER_FRACTION},{d.OUTLIER_SCALE}" if real else "0,1"
    if args.estimate is None:
        args.estimate = d.ESTIMATE if real else "mean"
    args.beams_defaulted = args.beams is None and real
    if args.beams_defaulted:
        args.beams = d.BEAMS




def _kld(args):
    """The KLD-sampling options as a :class:`~dyngrid.pf.kld.KLDConfig` (None when off)."""
    from dyngrid.errors import OptionError

    lo, hi = args.kld_min_particles, args.kld_max_particles
    if (lo is not None or hi is not None) and args.method not in KLD_METHODS:
        raise OptionError(f"KLD-sampling (--kld-*, or min/max_particles of --params) works with the methods "
                          f"{', '.join(KLD_METHODS)}, not {args.method} (its particles carry their own maps)")
    lo, hi = args.kld_min_particles, args.kld_max_particles
    if lo is None and hi is None:
        return None
    from dyngrid.pf.kld import KLDConfig

    lo = KLDConfig.n_min if lo is None else lo  # the other bound: AMCL's default
    hi = max(KLDConfig.n_max, lo) if hi is None else hi

    return KLDConfig(n_min=lo, n_max=hi, epsilon=args.kld_err, z=args.kld_z)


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
    p.add_argument("--weight", choices=RBPF_WEIGHTS, default="bz",
                   help="rbpf-hmm: Blake-Zisserman on ray-cast ranges (default, the paper's), the exact "
                        "hit/miss marginal likelihood, Blake-Zisserman marginalised over the cells' beliefs "
                        "(marginal), that with each run of dynamic cells on a beam one object, there or "
                        "not (objects), or with each patch of dynamic cells one object for all the beams "
                        "that meet it (joint)")
    p.add_argument("--prior", choices=("stationary", "map", "learned"), default="stationary",
                   help="rbpf-hmm: initial belief of the dynamic cells: the learned stationary occupancy "
                        "(default), MAP (the paper's m0), or the grid's belief at the end of its data moved "
                        "forward to the first scan (learned: for a grid learned on earlier logs of the place)")
    p.add_argument("--prior-clip", type=float, default=0.02, metavar="C",
                   help="rbpf-hmm: bound the initial beliefs of the dynamic cells to [C, 1 - C], 0 <= C < 0.5 "
                        "(default 0.02): how far the start trusts its prior")
    p.add_argument("--dynamic-rule", choices=("flip", "changed"), default="flip",
                   help="rbpf-hmm: dynamic cells are those that flip back and forth (default) or every cell "
                        "that changed in the learning data (also a car that came and stayed)")
    p.add_argument("--static-cells", choices=RBPF_STATIC_SOURCES, default="map",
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
                        "static-*: 0.9 when the log moves at most 0.3 m between scans, else 0; 0 = off, plain MCL, "
                        "the default of the others)")
    p.add_argument("--motion-outliers", default=None, metavar="FRACTION,SCALE",
                   help="contaminated odometry noise: this fraction of the particles draw each step with SCALE "
                        "times the noise (default 0.2,10 for mcl and static-*; 0,1 = off, PR Table 5.6, the "
                        "default of the others)")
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
    p.add_argument("--crossover", type=float, default=None,
                   help="Blake-Zisserman crossover d_c [m] (the paper's 1 m)")
    p.add_argument("--max-range", type=float, default=None,
                   help="readings at or beyond this [m] are no-return (default: the log's)")
    p.add_argument("--max-range-policy", choices=MAX_RANGE_POLICIES, default="skip",
                   help="no-return readings in every method's scan likelihood: skip them (default) or compare "
                        "them with the expected range (rbpf-hmm clears its local maps with them either way)")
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
    import sys
    from pathlib import Path

    import numpy as np

    from dyngrid.errors import OptionError
    from dyngrid.cli.bagopts import bag_topics
    from dyngrid.io.logs import read_log
    from dyngrid.io.mapserver import load_map
    from dyngrid.io.tum import write_tum
    from dyngrid.motion.odometry import OdometryMotionConfig
    from dyngrid.pf.mcl import MCLConfig, select_beams
    from dyngrid.methods import get_method
    from dyngrid.pf.runner import load_reference, run_localizer

    from dyngrid.cli.options import integer, real, seed
    from dyngrid.io.mapserver import map_inputs
    from dyngrid.io.outputs import JSON, PNG, TUM, Output, check_outputs, map_outputs, write_json
    from dyngrid.limits import MAX_BEAMS, MAX_COORDINATE_M, MAX_PARTICLES

    factory = get_method(args.method)  # unknown names fail before any file is read
    from dyngrid.cli.nav2opts import resolve

    resolved = resolve(args)  # --params: a Nav2 AMCL file sets the options the command line did not give
    from dyngrid.pf import defaults as real_defaults

    _method_defaults(args, real_defaults)
    integer(args.particles, "--particles", 1, MAX_PARTICLES, " (dyngrid.limits.MAX_PARTICLES)")
    integer(args.beams, "--beams", 0, MAX_BEAMS, " (dyngrid.limits.MAX_BEAMS)")
    real(args.ess_target, "--ess-target", 0.0, 1.0)
    real(args.lf_max_dist, "--lf-max-dist", 0.0, MAX_COORDINATE_M, open_lo=True)
    if args.ess_target >= 1.0:
        raise OptionError(f"--ess-target must be < 1, got {args.ess_target}")
    kld = _kld(args)
    seed(args.seed)
    integer(args.min_experiences, "--min-experiences", 0)
    for name in ("update_min_d", "update_min_a"):
        real(getattr(args, name), "--" + name.replace("_", "-"), 0.0)
    real(args.resample_ratio, "--resample-ratio", 0.0, 1.0)
    for name in ("sigma", "crossover", "max_range"):  # lengths [m]: positive, at most MAX_COORDINATE_M
        real(getattr(args, name), "--" + name.replace("_", "-"), 0.0, MAX_COORDINATE_M, open_lo=True)
    real(args.likelihood_scale, "--likelihood-scale", 0.0, 1.0, open_lo=True)
    real(args.prior_clip, "--prior-clip", 0.0)
    real(args.reject_prob, "--reject-prob", 0.0, 1.0)
    real(args.reject_delta, "--reject-delta", 0.0)
    outputs = [Output("--out", args.out, TUM), Output("--stats", args.stats, JSON),
               *map_outputs("--map-out", args.map_out), Output("--plot", args.plot, PNG)]
    if args.map_out is not None:
        outputs.append(Output("--map-out (its picture)", Path(args.map_out).with_suffix(".png"), PNG))
    check_outputs(outputs, [("LOG", args.log), *map_inputs("--map", args.map), ("--dynamic", args.dynamic),
                            *map_inputs("--static-map", args.static_map), ("--reference", args.reference),
                            ("--experiences", args.experiences)])
    init = numbers(args.init, "--init") if args.init is not None else None
    init_cov = numbers(args.init_cov, "--init-cov")
    alphas = numbers(args.alphas, "--alphas", 4)
    outlier_fraction, outlier_scale = numbers(args.motion_outliers, "--motion-outliers", 2)
    motion = OdometryMotionConfig(*alphas, outlier_fraction=outlier_fraction, outlier_scale=outlier_scale)
    config = MCLConfig(particles=args.particles, resample_ratio=args.resample_ratio,
                       update_min_d=args.update_min_d, update_min_a=args.update_min_a,
                       init_cov=tuple(init_cov), likelihood_scale=args.likelihood_scale,
                       ess_target=args.ess_target, estimate=args.estimate, kld=kld,
                       **_recovery(args.recovery))

    gridmap = load_map(args.map)
    topics = bag_topics(args)
    log = read_log(args.log, lenient=args.lenient, max_range=args.max_range, topics=topics)
    log = resolved.adapt_log(log, args)
    if args.reference is not None:
        reference = load_reference(args.reference, log, lenient=args.lenient, topics=topics)
    elif log.true_pose is not None and np.isfinite(log.true_pose).all(axis=1).any():
        reference = log.true_pose
    else:
        reference = None

    start = 0 if args.start is None else int(args.start)
    if not (0 <= start < len(log)):
        raise OptionError(f"--start must lie in [0, {len(log)}), got {start}")
    if args.mode == "tracking" and init is None:
        if reference is None:
            raise OptionError("tracking needs --init X,Y,THETA, a --reference, or TRUEPOS lines in the log")
        have = np.flatnonzero(np.isfinite(reference).all(axis=1))
        have = have[have >= start]
        if have.size == 0:
            raise OptionError(f"no reference pose at or after scan {start} to start tracking from")
        start = int(have[0])
        init = reference[start].tolist()

    if args.beams is not None and args.beams > log.num_beams and getattr(args, "beams_defaulted", False):
        args.beams = 0  # the default on a scan with fewer beams: all of them
    if args.beams is not None and args.beams > log.num_beams:
        raise OptionError(f"--beams {args.beams} is more than the {log.num_beams} beams of each scan of {args.log}")
    beams = None if args.beams == 0 else args.beams
    idx = select_beams(log.num_beams, beams)
    sensor_opts = {"max_range_policy": args.max_range_policy, "max_range": log.laser.max_range}
    if args.unknown_cells is not None:
        sensor_opts["unknown_occupied"] = args.unknown_cells == "occupied"
    elif args.method in REAL_LOG_METHODS:
        sensor_opts["unknown_occupied"] = real_defaults.UNKNOWN_OCCUPIED
    if args.sigma is not None:
        sensor_opts["sigma_hit"] = args.sigma
    if args.crossover is not None:
        sensor_opts["d_c"] = args.crossover
    sensor_opts.update(resolved.sensor_options)
    options = {"sensor": sensor_opts, "reject_prob": args.reject_prob, "reject_delta": args.reject_delta}
    if args.method == "rbpf-hmm":
        if args.dynamic is None:
            raise OptionError("--method rbpf-hmm needs --dynamic DYN.npz (learn one with 'dyngrid learn')")
        options["dynamic"] = args.dynamic
        options["rbpf"] = {"weight": args.weight, "prior": args.prior, "dynamic_rule": args.dynamic_rule,
                           "static_source": args.static_cells, "prior_clip": args.prior_clip}
        if (args.static_cells == "place") != (args.static_map is not None):
            raise OptionError("--static-cells place and --static-map PLACE.yaml go together")
        options["static_map"] = args.static_map
    elif args.map_out is not None:
        raise OptionError("--map-out needs --method rbpf-hmm (the only method that updates its map)")
    if args.method == "experience":
        if args.experiences is None:
            raise OptionError("--method experience needs --experiences DIR (one map per earlier session)")
        options["experiences"] = args.experiences
    rng = np.random.default_rng(args.seed)
    loc = factory(gridmap, log.laser, angles=log.laser.angles[idx], config=config, motion=motion, rng=rng,
                  sensor=_field_sensor(args, gridmap, log, resolved), options=options)
    gap = None  # --prior learned: how long after the grid's learning data the log starts [s]
    if args.method == "rbpf-hmm" and args.prior == "learned":
        gap = float(log.timestamps[start]) - float(loc.shared.t_ref)
        if gap < 0:
            print(f"dyngrid: note: the log starts {-gap:.0f} s before the end of the grid's learning data; "
                  "--prior learned starts from that end-of-data belief as it is (learn the grid on earlier logs "
                  "only)", file=sys.stderr)
    config, ess_note = _auto_ess(args, log, config)
    if ess_note is not None:
        loc.config = config
    res = run_localizer(loc, log, mode=args.mode, init_pose=init, reference=reference, start=start,
                        stop=args.stop, beam_index=idx, progress=args.progress)

    write_tum(args.out, res.timestamps, res.poses,
              header=f"dyngrid localize {args.method} {args.mode} on {args.map}: {Path(args.log).name}")
    stats = dict(res.stats)
    stats["config"] = {
        "log": str(args.log), "map": str(args.map), "method": args.method, "mode": args.mode,
        "particles": args.particles, "beams": int(idx.size), "seed": args.seed, "init": init,
        "init_cov": init_cov, "start_scan": start, "reference": args.reference,
        "motion": {"alpha1": motion.alpha1, "alpha2": motion.alpha2, "alpha3": motion.alpha3,
                   "alpha4": motion.alpha4, "min_trans": motion.min_trans,
                   "outlier_fraction": motion.outlier_fraction, "outlier_scale": motion.outlier_scale},
        "update_min_d": config.update_min_d, "update_min_a": config.update_min_a,
        "resample_ratio": config.resample_ratio, "resampler": config.resampler,
        "likelihood_scale": config.likelihood_scale, "ess_target": config.ess_target,
        "ess_target_from": ess_note or ("default" if getattr(args, "ess_auto", False) else "given"),
        "estimate": config.estimate,
        "kld": None if kld is None else {"min_particles": kld.n_min, "max_particles": kld.n_max,
                                         "pf_err": kld.epsilon, "pf_z": kld.z},
        "recovery_alpha_slow": config.recovery_alpha_slow, "recovery_alpha_fast": config.recovery_alpha_fast,
        "sensor": _sensor_description(loc), "max_range": log.laser.max_range,
    }
    stats["config"].update(resolved.record(args))
    if config.recovery:
        stats["injected_particles"] = int(getattr(loc, "injected", 0))
    if hasattr(loc, "local_map_stats"):
        stats.update(loc.local_map_stats())
    if args.method == "rbpf-hmm":
        stats["config"]["rbpf"] = dict(options["rbpf"], dynamic=str(args.dynamic))
        if gap is not None:
            stats["config"]["rbpf"]["start_after_grid_s"] = gap
    if args.method == "experience" and reference is not None:
        ok = loc.successes(reference[res.scan_index])
        stats["experiences"] = {n: bool(v) for n, v in zip(loc.names, ok)}
        stats["experiences_succeeded"] = int(ok.sum())
        stats["min_experiences"] = args.min_experiences
        stats["lost"] = loc.lost(ok, args.min_experiences)
    if args.map_out is not None:
        from dyngrid.io.mapserver import save_map

        current = loc.current_map("mean")
        save_map(current, args.map_out)
        _map_png(current, gridmap, Path(args.map_out).with_suffix(".png"), res.poses)
        stats["map_out"] = str(args.map_out)
    import resource

    stats["peak_rss_mb"] = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0
    if hasattr(getattr(loc, "weigher", None), "rejected_fraction") and loc.weigher.rejected_fraction:
        stats["rejected_beam_fraction_mean"] = float(np.mean(loc.weigher.rejected_fraction))
    write_json(args.stats, stats, indent=2)
    if args.plot:
        from dyngrid.pf.plot import plot_trajectory

        plot_trajectory(gridmap, res.poses, None if reference is None else reference[res.scan_index],
                        args.plot, title=f"{args.method} {args.mode}, {args.particles} particles")
    summary = [f"{stats['updates']} updates", f"median {stats['update_ms_median']:.1f} ms/update"]
    if args.mode == "global":
        summary.append("converged" if stats["converged"] else "not converged")
    if stats.get("rmse_m") is not None:
        summary.append(f"RMSE {stats['rmse_m']:.3f} m")
    if "success" in stats:
        summary.append("success" if stats["success"] else "FAILURE")
    print(f"{args.out}: " + ", ".join(summary))
    return 0


def _map_png(current, prior, path, poses) -> None:
    """The up-to-date map with what changed against the prior (new obstacles red, vanished ones blue)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import numpy as np

    fig, ax = plt.subplots(figsize=(7, 7 * current.height / max(current.width, 1)), constrained_layout=True)
    ax.imshow(1.0 - np.nan_to_num(current.prob, nan=0.5), cmap="gray", origin="lower", extent=current.extent,
              vmin=0, vmax=1)
    from dyngrid.rbpf.plot import change_overlay

    ax.imshow(change_overlay(current, prior), origin="lower", extent=current.extent, interpolation="nearest")
    ax.plot(poses[:, 0], poses[:, 1], "k-", lw=0.8)
    ax.set_title("RBPF-HMM up-to-date map (red: new, blue: gone)")
    from dyngrid.io.outputs import save_figure

    save_figure(fig, path, dpi=110)
    plt.close(fig)


def _sensor_description(loc) -> dict:
    s = getattr(getattr(loc, "weigher", None), "sensor", None)
    if s is None:
        return {}
    out = {"type": type(s).__name__}
    cfg = getattr(s, "config", None)
    if cfg is not None and hasattr(cfg, "to_dict"):
        out.update(cfg.to_dict())
    rc = getattr(s, "raycaster", None)
    if rc is not None:
        out["raycast_threshold"] = float(rc.threshold)
        out["raycast_unknown_occupied"] = bool(getattr(rc, "unknown_occupied", False))
        out["raycast_max_range"] = float(rc.max_range)
    w = getattr(loc, "weigher", None)
    if hasattr(w, "reject_prob"):
        out["reject_prob"] = w.reject_prob
        out["reject_delta"] = w.delta
    return out

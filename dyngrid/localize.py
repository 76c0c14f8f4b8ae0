"""Localize a log on a map with one method and write what ``dyngrid localize`` writes: :func:`localize`.

A :class:`LocalizeJob` names the inputs and outputs and carries the typed options
(:func:`dyngrid.options.method_options`, :func:`dyngrid.options.filter_options`); :func:`localize` reads the
map, the log and the reference (:mod:`dyngrid.io`), builds the localizer from the method registry
(:mod:`dyngrid.methods`), runs it (:func:`dyngrid.pf.runner.run_localizer`) and writes the trajectory (TUM),
the statistics (JSON), and on request the up-to-date map and a plot.

:func:`localize_defaults` gives the options a method takes when none is given: the real-log defaults of
:mod:`dyngrid.pf.defaults` for the MCL methods, the textbook's and the paper's values for the lifelong methods
(no tempering, Gaussian odometry noise, the mean, all beams, initial covariance 1, 1, 0.5), whose options were
measured with those.
"""

from __future__ import annotations

import sys
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any, Callable

#: Methods that take the real-log defaults of :mod:`dyngrid.pf.defaults`.
REAL_LOG_METHODS = ("mcl", "static-robust", "static-rejection")


def localize_defaults(method: str, mode: str) -> dict:
    """The defaults of ``method`` in ``mode`` (module docstring), in the vocabulary of :mod:`dyngrid.options`:
    ``particles``, ``init_cov``, ``ess_target`` (None: from the log, :func:`dyngrid.pf.defaults.ess_target_for`),
    ``motion_outliers``, ``direction_check``, ``estimate``, ``beams`` (None: all), ``unknown_occupied`` (None: the
    ray caster's), ``max_range_policy`` (no-return readings skipped; RBPF-HMM's by mode,
    :data:`dyngrid.config.RBPF_MAX_RANGE_DEFAULTS`) and ``weight_beams`` (RBPF-HMM's, by mode,
    :data:`dyngrid.config.RBPF_WEIGHT_BEAMS_DEFAULTS`; None for the other methods) and ``weight_beam_pick``
    (how RBPF-HMM picks them, :data:`dyngrid.config.RBPF_WEIGHT_BEAM_PICK_DEFAULTS`)."""
    from dyngrid.config import RBPF_MAX_RANGE_DEFAULTS, RBPF_WEIGHT_BEAM_PICK_DEFAULTS, RBPF_WEIGHT_BEAMS_DEFAULTS
    from dyngrid.pf import defaults as d

    real = method in REAL_LOG_METHODS
    return {"particles": d.PARTICLES_GLOBAL if mode == "global" else d.PARTICLES,
            "max_range_policy": RBPF_MAX_RANGE_DEFAULTS[mode] if method == "rbpf-hmm" else d.MAX_RANGE_POLICY,
            "weight_beams": RBPF_WEIGHT_BEAMS_DEFAULTS[mode] if method == "rbpf-hmm" else None,
            "weight_beam_pick": RBPF_WEIGHT_BEAM_PICK_DEFAULTS[mode] if method == "rbpf-hmm" else None,
            "init_cov": tuple(d.INIT_COV) if real else (1.0, 1.0, 0.5),
            "ess_target": None if real else 0.0,
            "motion_outliers": (d.OUTLIER_FRACTION, d.OUTLIER_SCALE) if real else (0, 1),
            "estimate": d.ESTIMATE if real else "mean",
            "direction_check": d.DIRECTION_CHECK if real else False,
            "beams": d.BEAMS if real else None,
            "unknown_occupied": d.UNKNOWN_OCCUPIED if real else None}


@dataclass(frozen=True, eq=False)
class LocalizeJob:
    """One ``dyngrid localize`` run.

    ``options``: the method's (:func:`dyngrid.options.method_options`); ``config``, ``motion``: the filter's
    (:func:`dyngrid.options.filter_options`); ``ess_auto``: set ``config.ess_target`` from the log's odometry
    (:func:`dyngrid.pf.defaults.ess_target_for`).  ``beams``: evenly spread beams per scan (None or 0: all);
    ``beams_fallback``: more than the log has means all (else an error).  ``init``: the tracking start pose
    (None: the reference at the first scan from ``start`` that has one).  ``reference``: a reference file
    (:func:`dyngrid.io.reference.load_reference`; None: the log's TRUEPOS lines).
    """

    log: str
    map: str
    method: str
    options: Any
    config: Any
    motion: Any
    out: str
    stats: str
    mode: str = "tracking"
    seed: int = 0
    init: tuple | None = None
    start: int | None = None
    stop: int | None = None
    beams: int | None = None
    beams_fallback: bool = False
    ess_auto: bool = False
    reference: str | None = None
    lenient: bool = False
    max_range: float | None = None
    topics: Any = None
    map_out: str | None = None
    plot: str | None = None
    progress: bool = False


def localize(job: LocalizeJob, *, adapt_log: Callable | None = None, record: Callable | None = None) -> dict:
    """Run ``job`` and write its outputs; returns the statistics written to ``job.stats``.

    ``adapt_log(log) -> log`` changes the log once read (a Nav2 parameter file's laser limits);
    ``record(effective) -> dict`` adds to the statistics' ``config`` what the caller records about its options,
    given ``effective = {"ess_target": ..., "beams": ...}``, the values the run used (beams 0: all).
    """
    import resource

    import numpy as np

    from dyngrid.errors import OptionError
    from dyngrid.io.logs import read_log
    from dyngrid.io.mapserver import load_map
    from dyngrid.io.outputs import write_json
    from dyngrid.io.reference import load_reference
    from dyngrid.io.tum import write_tum
    from dyngrid.methods import get_method, make_localizer
    from dyngrid.pf.runner import run_localizer
    from dyngrid.sensors.beam import subsample_beams

    get_method(job.method)  # unknown names fail before any file is read
    if job.map_out is not None and job.method != "rbpf-hmm":
        raise OptionError("--map-out needs --method rbpf-hmm (the only method that updates its map)")
    gridmap = load_map(job.map)
    log = read_log(job.log, lenient=job.lenient, max_range=job.max_range, topics=job.topics)
    if adapt_log is not None:
        log = adapt_log(log)
    if job.reference is not None:
        reference = load_reference(job.reference, log, lenient=job.lenient, topics=job.topics)
    elif log.true_pose is not None and np.isfinite(log.true_pose).all(axis=1).any():
        reference = log.true_pose
    else:
        reference = None

    start = 0 if job.start is None else int(job.start)
    if not (0 <= start < len(log)):
        raise OptionError(f"--start must lie in [0, {len(log)}), got {start}")
    init = None if job.init is None else list(job.init)
    if job.mode == "tracking" and init is None:
        if reference is None:
            raise OptionError("tracking needs --init X,Y,THETA, a --reference, or TRUEPOS lines in the log")
        have = np.flatnonzero(np.isfinite(reference).all(axis=1))
        have = have[have >= start]
        if have.size == 0:
            raise OptionError(f"no reference pose at or after scan {start} to start tracking from")
        start = int(have[0])
        init = reference[start].tolist()

    beams = 0 if job.beams is None else int(job.beams)
    if beams > log.num_beams and job.beams_fallback:
        beams = 0  # the default on a scan with fewer beams: all of them
    if beams > log.num_beams:
        raise OptionError(f"--beams {beams} is more than the {log.num_beams} beams of each scan of {job.log}")
    idx = subsample_beams(log.num_beams, None if beams == 0 else beams)

    config, ess_note = job.config, None
    if job.ess_auto:
        config, ess_note = _auto_ess(config, log)
    rng = np.random.default_rng(job.seed)
    loc = make_localizer(job.method, gridmap, log.laser, angles=log.laser.angles[idx], config=config,
                         motion=job.motion, rng=rng, options=job.options)
    gap = None  # --prior learned: how long after the grid's learning data the log starts [s]
    if job.method == "rbpf-hmm" and job.options.rbpf.prior == "learned":
        gap = float(log.timestamps[start]) - float(loc.shared.t_ref)
        if gap < 0:
            print(f"dyngrid: note: the log starts {-gap:.0f} s before the end of the grid's learning data; "
                  "--prior learned starts from that end-of-data belief as it is (learn the grid on earlier logs "
                  "only)", file=sys.stderr)
    res = run_localizer(loc, log, mode=job.mode, init_pose=init, reference=reference, start=start,
                        stop=job.stop, beam_index=idx, progress=job.progress)

    write_tum(job.out, res.timestamps, res.poses,
              header=f"dyngrid localize {job.method} {job.mode} on {job.map}: {Path(job.log).name}")
    motion, kld = job.motion, config.kld
    stats = dict(res.stats)
    stats["config"] = {
        "log": str(job.log), "map": str(job.map), "method": job.method, "mode": job.mode,
        "particles": config.particles, "beams": int(idx.size), "seed": job.seed, "init": init,
        "init_cov": list(config.init_cov), "start_scan": start, "reference": job.reference,
        "motion": {"alpha1": motion.alpha1, "alpha2": motion.alpha2, "alpha3": motion.alpha3,
                   "alpha4": motion.alpha4, "min_trans": motion.min_trans,
                   "outlier_fraction": motion.outlier_fraction, "outlier_scale": motion.outlier_scale},
        "update_min_d": config.update_min_d, "update_min_a": config.update_min_a,
        "resample_ratio": config.resample_ratio, "resampler": config.resampler,
        "likelihood_scale": config.likelihood_scale, "ess_target": config.ess_target,
        "ess_target_from": ess_note or ("default" if job.ess_auto else "given"),
        "estimate": config.estimate,
        "direction_check": None if config.direction_check is None else {
            "steps_checked": int(getattr(loc.direction_checker, "checked", 0)),
            "steps_reversed": int(getattr(loc.direction_checker, "reversed", 0))},
        "kld": None if kld is None else {"min_particles": kld.n_min, "max_particles": kld.n_max,
                                         "pf_err": kld.epsilon, "pf_z": kld.z},
        "recovery_alpha_slow": config.recovery_alpha_slow, "recovery_alpha_fast": config.recovery_alpha_fast,
        "sensor": _sensor_description(loc), "max_range": log.laser.max_range,
    }
    if record is not None:
        stats["config"].update(record({"ess_target": config.ess_target, "beams": beams}))
    if config.recovery:
        stats["injected_particles"] = int(getattr(loc, "injected", 0))
    if hasattr(loc, "local_map_stats"):
        stats.update(loc.local_map_stats())
    if job.method == "rbpf-hmm":
        rb = job.options.rbpf
        stats["config"]["rbpf"] = {"weight": rb.weight, "prior": rb.prior, "dynamic_rule": rb.dynamic_rule,
                                   "static_source": rb.static_source, "prior_clip": rb.prior_clip,
                                   "weight_beams": rb.weight_beams, "weight_beam_pick": rb.weight_beam_pick,
                                   "max_range_policy": rb.max_range_policy,
                                   "dynamic": str(job.options.dynamic)}
        if gap is not None:
            stats["config"]["rbpf"]["start_after_grid_s"] = gap
    if job.method == "experience" and reference is not None:
        ok = loc.successes(reference[res.scan_index])
        stats["experiences"] = {n: bool(v) for n, v in zip(loc.names, ok)}
        stats["experiences_succeeded"] = int(ok.sum())
        stats["min_experiences"] = job.options.min_experiences
        stats["lost"] = loc.lost(ok, job.options.min_experiences)
    if job.map_out is not None:
        from dyngrid.io.mapserver import save_map

        current = loc.current_map("mean")
        save_map(current, job.map_out)
        _map_png(current, gridmap, Path(job.map_out).with_suffix(".png"), res.poses)
        stats["map_out"] = str(job.map_out)
    stats["peak_rss_mb"] = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0
    if hasattr(getattr(loc, "weigher", None), "rejected_fraction") and loc.weigher.rejected_fraction:
        stats["rejected_beam_fraction_mean"] = float(np.mean(loc.weigher.rejected_fraction))
    write_json(job.stats, stats, indent=2)
    if job.plot:
        from dyngrid.pf.plot import plot_trajectory

        plot_trajectory(gridmap, res.poses, None if reference is None else reference[res.scan_index],
                        job.plot, title=f"{job.method} {job.mode}, {config.particles} particles")
    return stats


def _auto_ess(config, log):
    """``config`` with the tempering target of the log (:func:`dyngrid.pf.defaults.ess_target_for`), and the
    note STATS.json records about it."""
    from dyngrid.pf.defaults import SPARSE_STEP_M, ess_target_for, median_step

    step = median_step(log.odom)
    ess = ess_target_for(log.odom)
    return (replace(config, ess_target=ess),
            f"auto: median odometry step {step:.3f} m between scans {'<=' if ess else '>'} {SPARSE_STEP_M} m")


def _map_png(current, prior, path, poses) -> None:
    """The up-to-date map with what changed against the prior (new obstacles red, vanished ones blue)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import numpy as np

    from dyngrid.io.outputs import save_figure
    from dyngrid.rbpf.plot import change_overlay

    fig, ax = plt.subplots(figsize=(7, 7 * current.height / max(current.width, 1)), constrained_layout=True)
    ax.imshow(1.0 - np.nan_to_num(current.prob, nan=0.5), cmap="gray", origin="lower", extent=current.extent,
              vmin=0, vmax=1)
    ax.imshow(change_overlay(current, prior), origin="lower", extent=current.extent, interpolation="nearest")
    ax.plot(poses[:, 0], poses[:, 1], "k-", lw=0.8)
    ax.set_title("RBPF-HMM up-to-date map (red: new, blue: gone)")
    save_figure(fig, path, dpi=110)
    plt.close(fig)


def _sensor_description(loc) -> dict:
    """The localizer's scan model for STATS.json: its class, config and ray caster."""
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

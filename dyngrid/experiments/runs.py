"""One run of one method: :func:`run_one` turns a :class:`Task` into a flat result row.

Methods (Tipaldi et al. 2013, Sec. 6; ``docs/algorithms.md`` §6), all with the same motion model, the same
Blake–Zisserman beam model (occupancy threshold 0.6, crossover 1 m), the same particle count and seed:

=====================  ======================================================================================
``mcl-gt``             registry ``mcl`` on the session's own ground-truth map (upper bound)
``mcl-s``              registry ``mcl`` on the MCL-S map (all sessions as one run)
``mcl-tm``             registry ``mcl-tm`` (temporary maps) on the MCL-S map
``rbpf-hmm``           registry ``rbpf-hmm`` with the leave-one-out dynamic grid, initial map the spec's ``prior``
                       (``history="earlier"``: the map and the grid of the earlier sessions only, as for
                       ``mcl-s``, ``mcl-tm`` and the experiences)
``rbpf-periodic``      registry ``rbpf-hmm`` with the time-aware grid of the earlier sessions
                       (``history="earlier"``; :mod:`dyngrid.hmm.periodic`): its shared belief starts from and
                       relaxes to ``b = start_belief(grid, t)`` at the time ``t`` of the run's first scan,
                       on the dynamic cells of the homogeneous model (the same rates), on the map of the
                       earlier sessions
``static-rejection``   registry ``static-rejection`` on the empty-place map
``static-robust``      registry ``static-robust`` on the empty-place map
``experience``         experience maps (Churchill & Newman 2012) as the paper ran them (Sec. 6.4): one
                       registry-``mcl`` localizer per *other* session (:func:`experience_sources`: with
                       ``history="earlier"`` per earlier session, or per earlier session at the same time
                       of day and the one right before) on that session's map as the robot
                       mapped it (its log from its TRUEPOS, log-odds: ``cache/mapped/``), all started like
                       the tracking run; the row counts how many succeed at both threshold pairs — "lost for
                       N" means fewer than N succeed, so Fig. 13's curve over N comes from these counts.
``experience-gt``      the same on the other sessions' *ground-truth* maps (the simulator's exact maps, which
                       no robot has): an upper bound of experience maps.
=====================  ======================================================================================

A method whose registry entry does not exist raises :class:`MethodUnavailable` naming it; no row is ever made
up.  Every method's options come from the spec through :mod:`dyngrid.options` (:func:`_values`: the spec's
fields are that module's names).

Random start: the run's seed (:func:`dyngrid.experiments.protocol.run_seed`) seeds two independent streams,
``default_rng([seed, 0])`` for the start (a uniformly drawn scan of the session with a ground-truth pose and
enough filter updates after it) and ``default_rng([seed, 1])`` for the filter (initial particles, motion
noise, resampling).  The start depends only on the session, the run index and the mode, so every method
gets the same one.

Workers keep the logs, maps, ray casters and dynamic grids they have loaded (keyed by path) for the next task.
``peak_rss_mb`` is the process' peak resident memory during the run (Linux: ``VmHWM`` after resetting it at
the start of the run; with several runs in one process at once, as Dask threads, it is their common peak).
"""

from __future__ import annotations

import os
import resource
import socket
import time
from dataclasses import dataclass

import numpy as np

from dyngrid.errors import InputError, OptionError
from dyngrid.experiments.protocol import ExperimentSpec, run_seed
from dyngrid.experiments.prepare import PreparedDay

#: The registry name (dyngrid.methods) each harness method needs.
REGISTRY_NAME = {"mcl-gt": "mcl", "mcl-s": "mcl", "mcl-tm": "mcl-tm", "rbpf-hmm": "rbpf-hmm",
                 "rbpf-periodic": "rbpf-hmm", "static-rejection": "static-rejection", "static-robust": "static-robust",
                 "experience": "mcl", "experience-gt": "mcl"}

#: Row columns, in CSV order, with their types (for reading the CSV back).
COLUMNS = {
    "experiment": str, "session": str, "method": str, "mode": str, "run": int, "seed": int,
    "particles": int, "beams": int, "start_scan": int, "stop_scan": int, "scans": int, "updates": int,
    "resamples": int, "converged": bool, "convergence_time_s": float, "convergence_confirmed_s": float,
    "success": bool, "failure": bool, "success_tight": bool,
    "error_m": float, "error_rad": float, "err2_mean": float, "err2_var": float, "err_n": int,
    "final_error_m": float, "final_error_rad": float, "conv_error_m": float, "conv_error_rad": float,
    "experiences": int, "exp_ok_loose": int, "exp_ok_tight": int,
    "local_map_cells_mean": float, "local_map_cells_max": int, "local_map_bytes_max": int, "dynamic_cells": int,
    "update_ms_median": float, "update_ms_p90": float, "wall_s": float, "peak_rss_mb": float, "host": str,
}
#: Columns that measure the machine, not the algorithm: excluded when comparing rows of two executions.
TIMING_COLUMNS = ("update_ms_median", "update_ms_p90", "wall_s", "peak_rss_mb", "host")


class MethodUnavailable(OptionError):
    """The localizer a method needs is not registered in :mod:`dyngrid.methods`."""


@dataclass(frozen=True)
class Task:
    """One run: (experiment, session, method, mode, run index, seed) plus the resolved spec and day."""

    experiment: str
    session: str
    method: str
    mode: str
    run: int
    seed: int
    spec: ExperimentSpec
    day: PreparedDay

    @property
    def key(self) -> tuple:
        """Identity of the row in ``runs.csv`` (finished keys are skipped on restart)."""
        return (self.session, self.method, self.mode, self.run)


def make_tasks(spec: ExperimentSpec, day: PreparedDay) -> list[Task]:
    """All tasks of an experiment, ordered run-major (run 0 of every session and method first), so a partial
    experiment already covers every session and method evenly."""
    sessions = spec.sessions if spec.sessions is not None else day.session_names
    for s in sessions:
        day.session(s)
    if spec.history == "earlier":  # the lifelong setting: a session needs an earlier one
        sessions = [s for s in sessions if day.earlier_sessions(s)]
    out = []
    for run in range(spec.runs):
        for s in sessions:
            seed = run_seed(spec.base_seed, s, run)
            for mode in spec.modes:
                for m in spec.methods:
                    out.append(Task(spec.name, s, m, mode, run, seed, spec, day))
    return out


def available(method: str) -> bool:
    """Whether ``method`` can run: its localizer is registered (:mod:`dyngrid.methods`)."""
    from dyngrid.methods import method_names

    return method in REGISTRY_NAME and REGISTRY_NAME[method] in method_names()


def check_method(method: str) -> None:
    """Raise :class:`MethodUnavailable` when ``method`` cannot run in this dyngrid."""
    from dyngrid.methods import method_names

    if method not in REGISTRY_NAME:
        raise OptionError(f"unknown method {method!r}; valid: {', '.join(REGISTRY_NAME)}")
    if not available(method):
        raise MethodUnavailable(f"method {method} is not available in this dyngrid: the localizer registry "
                                f"(dyngrid.methods) has no {REGISTRY_NAME[method]!r} "
                                f"(registered: {', '.join(method_names())})")


class _Timed:
    """Feeds scan times to a localizer whose ``update(odom, ranges, t)`` needs them (RBPF-HMM's HMM
    prediction runs in continuous time) when the runner calls ``update(odom, ranges)``: the runner calls it
    once per scan, in order, from ``start``; everything else is delegated."""

    def __init__(self, loc, timestamps, start: int):
        self._loc = loc
        self._t = np.asarray(timestamps, dtype=np.float64)
        self._i = int(start)

    def update(self, odom, ranges, t=None):
        if t is None:
            t = float(self._t[self._i])
        self._i += 1
        return self._loc.update(odom, ranges, t)

    def __getattr__(self, name):
        return getattr(self._loc, name)


# ------------------------------------------------------------------------------------------ worker caches
_CACHE: dict = {}


def _cached(kind: str, key, make):
    k = (kind, key)
    if k not in _CACHE:
        if len(_CACHE) > 64:
            _CACHE.clear()
        _CACHE[k] = make()
    return _CACHE[k]


def _log(path: str):
    from dyngrid.io.carmen import read_scanlog

    return _cached("log", path, lambda: read_scanlog(path))


def _map(path: str):
    from dyngrid.io.mapserver import load_map

    return _cached("map", path, lambda: load_map(path))


def _values(task: Task) -> dict:
    """The experiment's settings in the vocabulary of :mod:`dyngrid.options` (the spec's own field names;
    RBPF-HMM's no-return policy, beams in the weight and their pick those of the task's mode)."""
    spec = task.spec
    return dict(spec.to_dict(), particles=spec.particles(task.mode), likelihood_scale=float(spec.likelihood_scale),
                rbpf_max_range_policy=spec.rbpf_policy(task.mode), weight_beams=spec.rbpf_beams(task.mode),
                weight_beam_pick=spec.rbpf_pick(task.mode))


def _sensor(path: str, beam, laser):
    """The beam model :class:`~dyngrid.options.BeamOptions` ``beam`` describes on the map at ``path``
    (cached per map and options)."""
    return _cached("sensor", (path, beam, float(laser.max_range)), lambda: beam.build(_map(path), laser))


def _dynamic(path: str):
    from dyngrid.hmm.dynamic_grid import load_dynamic

    return _cached("dynamic", path, lambda: load_dynamic(path))


def _smoothed(path: str):
    """``(belief (H, W), time [s])`` of a prepared smoothed-belief file (cached per process)."""
    def make():
        try:
            with np.load(path, allow_pickle=False) as z:
                return np.array(z["belief"], dtype=np.float64), float(z["time"])
        except (OSError, ValueError, KeyError) as err:
            raise InputError(f"not a readable smoothed-belief file: {err}", path) from None

    return _cached("smoothed", path, make)


def _grid_path(task: Task) -> str:
    """RBPF-HMM's dynamic grid: learned on the other sessions, or (``history="earlier"``) on the earlier ones
    (``rbpf-periodic``: with the time-aware model)."""
    if task.method == "rbpf-periodic":
        return task.day.earlier_periodic_grid(task.session)
    if task.spec.history == "earlier":
        return task.day.earlier_grid(task.session)
    return task.day.dynamic_grid(task.session)


def _place_map(task: Task):
    """The empty place's map for RBPF-HMM's ``static_source="place"`` (else None)."""
    if task.spec.static_source != "place":
        return None
    if task.day.static_map is None:
        raise OptionError(f"static_source 'place' needs the map of the empty place: the manifest of "
                          f"{task.day.data_dir} has no static_map")
    return _map(task.day.static_map)


def _rbpf_options(task: Task, t_run: float | None = None):
    """RBPF-HMM's :class:`~dyngrid.options.RBPFHMMOptions` from the spec: its dynamic grid, the empty place's map
    (``static_source="place"``) and the initial belief with that belief's time (None unless ``prior`` is
    ``"smoothed"``: the belief at the session's first scan, which RBPFConfig's stationary start takes, or
    ``"learned"``: the grid's belief at the end of its data; either moved forward from then).
    ``rbpf-periodic``: ``b = start_belief(grid, t_run)`` (``t_run`` [s]: the run's first scan) is the initial
    belief at ``t_run`` and the belief unobserved cells relax to."""
    from dyngrid.hmm.periodic import start_belief
    from dyngrid.options import method_options

    spec = task.spec
    dg = _dynamic(_grid_path(task))
    initial = t_initial = stationary = None
    if task.method == "rbpf-periodic":
        if dg.periodic is None:
            raise InputError("rbpf-periodic needs a grid with the time-aware model (dyngrid learn --model "
                             "periodic)", _grid_path(task))
        if t_run is None:
            raise OptionError("rbpf-periodic needs the time of the run's first scan")
        stationary = start_belief(dg, float(t_run))
        initial, t_initial = stationary, float(t_run)
        values = dict(_values(task), prior="stationary", dynamic=dg, static_map=_place_map(task),
                      initial=initial, t_initial=t_initial, stationary=stationary)
        return method_options("rbpf-hmm", values)
    if spec.prior == "learned":
        initial, t_initial = dg.occupancy, float(dg.last_time)
    elif spec.prior == "smoothed":
        initial, t_initial = _smoothed(task.day.smoothed_belief(task.session))
    values = dict(_values(task), prior={"smoothed": "stationary"}.get(spec.prior, spec.prior), dynamic=dg,
                  static_map=_place_map(task), initial=initial, t_initial=t_initial)
    return method_options("rbpf-hmm", values)


def _reset_peak_rss() -> bool:
    """Reset the kernel's peak-RSS mark of this process (Linux ``clear_refs`` 5); False where unsupported."""
    try:
        with open("/proc/self/clear_refs", "w") as fh:
            fh.write("5")
        return True
    except OSError:
        return False


def _peak_rss_mb() -> float:
    """Peak resident set size [MB]: ``VmHWM`` (since the last reset) on Linux, else ``ru_maxrss``.

    ``ru_maxrss`` alone would be wrong in pool workers: Linux carries the parent's peak over fork + exec.
    """
    try:
        with open("/proc/self/status") as fh:
            for line in fh:
                if line.startswith("VmHWM:"):
                    return float(line.split()[1]) / 1024.0
    except OSError:
        pass
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0


# ------------------------------------------------------------------------------------------ start selection
def update_schedule(odom, start: int, stop: int, min_d: float, min_a: float, limit: int | None = None):
    """Scan indexes in ``[start, stop)`` at which an MCL filter updates (:func:`dyngrid.pf.mcl.moved_enough`:
    the first scan, then whenever the odometry moved ``≥ min_d`` [m] or turned ``≥ min_a`` [rad] since the
    last update); at most ``limit`` of them."""
    from dyngrid.pf.mcl import moved_enough

    odom = np.asarray(odom, dtype=np.float64)
    out = []
    last = None
    for i in range(int(start), int(stop)):
        o = odom[i]
        if moved_enough(last, o, min_d, min_a):
            out.append(i)
            last = o
            if limit is not None and len(out) >= limit:
                break
    return np.array(out, dtype=np.int64)


def choose_start(log, reference, mode: str, spec: ExperimentSpec, rng: np.random.Generator,
                 max_draws: int = 1000) -> tuple[int, int]:
    """``(start, stop)`` scan range of a run: a start drawn uniformly among the scans with a reference pose,
    redrawn until ``tracking_steps`` (tracking) or ``global_steps`` (global) filter updates fit before the
    session ends; ``stop`` is one past the scan of the last of them (global without a step limit: the end)."""
    have = np.flatnonzero(np.all(np.isfinite(reference), axis=1))
    if have.size == 0:
        raise OptionError(f"{log.source}: no scan has a ground-truth pose")
    steps = spec.tracking_steps if mode == "tracking" else spec.global_steps
    n = len(log)
    for _ in range(max_draws):
        start = int(have[rng.integers(0, have.size)])
        if steps is None:
            return start, n
        sched = update_schedule(log.odom, start, n, spec.update_min_d, spec.update_min_a, limit=steps)
        if sched.size >= steps:
            return start, int(sched[steps - 1]) + 1
    raise OptionError(f"{log.source}: the session is too short for runs of {steps} filter updates "
                      f"(mode {mode}); lower the step count")


# ------------------------------------------------------------------------------------------ scoring
def _err_stats(d, use) -> dict:
    """Mean position error, squared error mean / variance and their count over the scans ``use``."""
    if not use.any():
        return {"err2_mean": None, "err2_var": None, "err_n": 0}
    e2 = d[use] ** 2
    return {"err2_mean": float(e2.mean()), "err2_var": float(e2.var()), "err_n": int(e2.size)}


def score(result, mode: str, spec: ExperimentSpec) -> dict:
    """Row fields of a :class:`~dyngrid.pf.runner.RunResult` under the paper's tests.

    Tracking: success when the mean position / heading error over the run is below the thresholds (Sec. 6.3:
    "compute the mean error with respect to the ground truth"); Error² over all scans of the run.
    Global: success when the filter converged and its estimate at the end of the run is within the thresholds
    (as :func:`dyngrid.pf.runner.run_localizer`); Error² over the scans after convergence was confirmed.  The
    error at the confirmation scan is kept as ``conv_error_*``: with 180 beams and the BZ model the particle
    set often collapses at the first updates, so that moment says little about where the filter settles.
    """
    st = result.stats
    d, a = result.errors_m, result.errors_rad
    have = np.isfinite(d) & np.isfinite(a)
    tt = result.timestamps - result.timestamps[0]
    row = {"converged": bool(st["converged"]), "convergence_time_s": st.get("convergence_time"),
           "convergence_confirmed_s": st.get("convergence_confirmed_time"),
           "final_error_m": st.get("final_error_m"), "final_error_rad": st.get("final_error_rad"),
           "conv_error_m": None, "conv_error_rad": None}
    lo, ti = spec.loose, spec.tight
    if mode == "tracking":
        use = have
        if use.any():
            em, ea = float(np.mean(d[use])), float(np.mean(a[use]))
            ok = em < lo.max_error_m and ea < lo.max_error_rad
            ok_t = em < ti.max_error_m and ea < ti.max_error_rad
        else:
            em = ea = None
            ok = ok_t = False
    else:
        use = np.zeros_like(have)
        em = ea = None
        ok = ok_t = False
        if st["converged"] and st.get("convergence_confirmed_time") is not None:
            after = have & (tt >= st["convergence_confirmed_time"] - 1e-9)
            if after.any():
                k = int(np.flatnonzero(after)[0])
                row["conv_error_m"], row["conv_error_rad"] = float(d[k]), float(a[k])
                last = int(np.flatnonzero(have)[-1])
                ok = d[last] < lo.max_error_m and a[last] < lo.max_error_rad
                ok_t = d[last] < ti.max_error_m and a[last] < ti.max_error_rad
                use = after
                em, ea = float(np.mean(d[use])), float(np.mean(a[use]))
    row.update({"success": bool(ok), "failure": not bool(ok), "success_tight": bool(ok_t),
                "error_m": em, "error_rad": ea})
    row.update(_err_stats(d, use))
    return row


# ------------------------------------------------------------------------------------------ one run
def _common(task: Task):
    from dyngrid.options import filter_options
    from dyngrid.sensors.beam import subsample_beams
    from dyngrid.pf.stats import ConvergenceCriteria

    spec = task.spec
    s = task.day.session(task.session)
    log = _log(s.log)
    if log.true_pose is None:
        raise OptionError(f"{s.log}: the session has no TRUEPOS ground truth to score against")
    idx = subsample_beams(log.num_beams, spec.beams)
    config, motion = filter_options(REGISTRY_NAME[task.method], _values(task))
    criteria = ConvergenceCriteria(spec.max_det_xy, spec.max_var_theta, spec.min_travel_m)
    return log, idx, config, motion, criteria


def _localizer(task: Task, method: str, map_path: str, log, idx, config, motion, rng, start: int):
    """Build the localizer of ``method`` on the map at ``map_path`` from the method registry, with the options
    :func:`dyngrid.options.method_options` builds from the spec."""
    import inspect

    from dyngrid.methods import make_localizer
    from dyngrid.options import method_options

    check_method(method)
    reg = REGISTRY_NAME[method]
    if reg == "rbpf-hmm":
        options, sensor = _rbpf_options(task, float(log.timestamps[start])), None
    else:
        options = method_options(reg, _values(task))
        sensor = _sensor(map_path, options.sensor, log.laser)  # the static map's model, built once per worker
    loc = make_localizer(reg, _map(map_path), log.laser, angles=log.laser.angles[idx], config=config,
                         motion=motion, rng=rng, sensor=sensor, options=options)
    try:
        needs_t = "t" in inspect.signature(loc.update).parameters
    except (TypeError, ValueError):
        needs_t = False
    return _Timed(loc, log.timestamps, start) if needs_t else loc


def _map_of(task: Task, method: str) -> str:
    day = task.day
    if method == "mcl-gt":
        return day.gt_map(task.session)
    if method in ("mcl-s", "mcl-tm", "rbpf-hmm", "rbpf-periodic"):
        if task.spec.history == "earlier":
            return day.earlier_map(task.session)
        if day.mcl_s_map is None:
            raise OptionError(f"{method} needs the MCL-S map; prepare the day with it")
        return day.mcl_s_map
    if method in ("static-rejection", "static-robust"):
        if day.static_map is None:
            raise OptionError(f"{method} needs the map of the empty place: the manifest of {day.data_dir} has "
                              "no static_map")
        return day.static_map
    raise OptionError(f"no map rule for method {method!r}")


def experience_sources(task: Task) -> list:
    """The sessions whose maps the experience maps of ``task`` hold: every other session (``history="all"``),
    every earlier one (``"earlier"``), or (``experience_sessions="same-hour"``) the earlier ones that started
    at the test session's time of day (``start_s``) and the session right before it."""
    day, spec = task.day, task.spec
    if spec.history != "earlier":
        return [s for s in day.session_names if s != task.session]
    before = list(day.earlier_sessions(task.session))
    if spec.experience_sessions == "all":
        return before
    me = day.session(task.session)
    keep = {o for o in before if abs(day.session(o).start_s - me.start_s) < 1.0}
    if before:
        keep.add(before[-1])
    return [o for o in before if o in keep]


def run_one(task: Task) -> dict:
    """Run ``task`` and return its row (see :data:`COLUMNS`; missing values are ``None``).

    Raises
    ------
    MethodUnavailable
        The method's localizer is not registered.
    """
    from dyngrid.pf.runner import run_localizer

    tic = time.perf_counter()
    _reset_peak_rss()
    check_method(task.method)
    spec = task.spec
    log, idx, config, motion, criteria = _common(task)
    ref = np.asarray(log.true_pose, dtype=np.float64)
    start, stop = choose_start(log, ref, task.mode, spec, np.random.default_rng([task.seed, 0]))
    init_cov = np.diag(np.asarray(spec.init_cov, dtype=np.float64))
    row = {c: None for c in COLUMNS}
    row.update({"experiment": task.experiment, "session": task.session, "method": task.method,
                "mode": task.mode, "run": task.run, "seed": task.seed, "particles": config.particles,
                "beams": int(idx.size), "start_scan": start, "stop_scan": stop, "scans": stop - start})

    def go(loc):
        return run_localizer(loc, log, mode=task.mode, init_pose=ref[start], init_cov=init_cov, reference=ref,
                             start=start, stop=stop, beam_index=idx, criteria=criteria,
                             max_error_m=spec.loose.max_error_m, max_error_rad=spec.loose.max_error_rad)

    if task.method in ("experience", "experience-gt"):
        from dyngrid.baselines.experience import ExperienceLocalizer

        others = experience_sources(task)
        if not others:
            raise OptionError("experience maps need at least one other session")
        # one MCL per experience (every other session's map), every one with the run's seed
        map_of = task.day.mapped_map if task.method == "experience" else task.day.gt_map
        locs = [_localizer(task, "experience", map_of(o), log, idx, config, motion,
                           np.random.default_rng([task.seed, 1]), start) for o in others]
        exp = ExperienceLocalizer(locs, others)
        res = go(exp)
        r = ref[start:stop]
        ok_l = exp.successes(r, spec.loose.max_error_m, spec.loose.max_error_rad)
        ok_t = exp.successes(r, spec.tight.max_error_m, spec.tight.max_error_rad)
        row.update({"experiences": len(others), "exp_ok_loose": int(ok_l.sum()), "exp_ok_tight": int(ok_t.sum()),
                    "updates": res.stats["updates"], "resamples": res.stats["resamples"],
                    "update_ms_median": res.stats["update_ms_median"],
                    "update_ms_p90": res.stats["update_ms_p90"]})
    else:
        loc = _localizer(task, task.method, _map_of(task, task.method), log, idx, config, motion,
                         np.random.default_rng([task.seed, 1]), start)
        res = go(loc)
        row.update(score(res, task.mode, spec))
        row.update({"updates": res.stats["updates"], "resamples": res.stats["resamples"],
                    "update_ms_median": res.stats["update_ms_median"],
                    "update_ms_p90": res.stats["update_ms_p90"]})
        if hasattr(loc, "local_map_stats"):
            lm = loc.local_map_stats()
            for k in ("local_map_cells_mean", "local_map_cells_max", "local_map_bytes_max", "dynamic_cells"):
                row[k] = lm.get(k)
    row["wall_s"] = time.perf_counter() - tic
    row["peak_rss_mb"] = _peak_rss_mb()
    row["host"] = f"{socket.gethostname()}:{os.getpid()}"
    return row

"""Run a localizer over a :class:`~dyngrid.io.scanlog.ScanLog` and score it.

:func:`run_localizer` feeds every scan (odometry from ``log.odom``) to an :class:`~dyngrid.pf.mcl.MCL`-like
object, records a pose for *every* scan — the filter's mean at its last update composed with the odometry
increment since then, ``mean ⊕ (odom_last_update ⊖ odom_now)`` — and returns the statistics below.

Statistics (``RunResult.stats``)
--------------------------------
``updates``, ``particles``, ``beams``, ``scans``
``update_ms_median``, ``update_ms_p90``, ``update_ms_mean``
    Wall-clock time of one filter update (predict + weight + resample + estimate) [ms].
``update_cpu_ms_median``
    CPU time of the process during one update [ms] (all threads).
``particles_mean``
    Mean particle count over the updates (varies with KLD-sampling).
``converged``, ``convergence_time``, ``convergence_confirmed_time``
    The paper's convergence test (:class:`~dyngrid.pf.stats.ConvergenceMonitor`, travel measured on the
    odometry); times in seconds since the first scan of the run.  In tracking mode the test is reported too.
With a reference (per-scan poses, NaN where missing):
``rmse_m``, ``rmse_rad``, ``mean_error_m``, ``mean_error_rad``, ``max_error_m``
    Over the scans with a reference — in global mode only those after convergence was confirmed.
``final_error_m``, ``final_error_rad``
    At the last scan with a reference.
``diverged``
    Tracking: some scan with a reference had an error ≥ 1 m or ≥ 0.5 rad.
``success``
    Tracking: mean errors within 1 m / 0.5 rad (the paper's tracking test) and never diverged;
    global: converged and the final error within 1 m / 0.5 rad.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field

import numpy as np

from dyngrid.errors import InputError, OptionError
from dyngrid.geometry import ominus, oplus
from dyngrid.pf.stats import ConvergenceCriteria, ConvergenceMonitor, pose_error

MODES = ("tracking", "global")


@dataclass
class RunResult:
    """Trajectory (one pose per scan processed) and statistics of one localization run."""

    timestamps: np.ndarray
    poses: np.ndarray
    stats: dict
    scan_index: np.ndarray
    errors_m: np.ndarray | None = None
    errors_rad: np.ndarray | None = None
    extra: dict = field(default_factory=dict)


def run_localizer(localizer, log, *, mode: str = "tracking", init_pose=None, init_cov=None,
                  reference: np.ndarray | None = None, start: int = 0, stop: int | None = None,
                  beam_index: np.ndarray | None = None, criteria: ConvergenceCriteria = ConvergenceCriteria(),
                  max_error_m: float = 1.0, max_error_rad: float = 0.5,
                  progress: bool = False) -> RunResult:
    """Localize ``log`` with ``localizer`` (an initialised-on-demand :class:`~dyngrid.pf.mcl.MCL`).

    Parameters
    ----------
    localizer : MCL
        Its ``angles`` must be the bearings of the beams selected by ``beam_index``.
    log : ScanLog
    mode : {"tracking", "global"}
        Tracking initialises ``N(init_pose, init_cov)``; global initialises uniformly over free space.
    init_pose : (3,) array
        Required for tracking.
    reference : (len(log), 3) array, optional
        Reference robot pose per scan (NaN where unknown).
    start, stop : int
        Scan range to run over.
    beam_index : (B,) int array, optional
        Beams of each scan to use (default all).
    progress : bool
        Show a tqdm progress bar.
    """
    if mode not in MODES:
        raise OptionError(f"unknown mode {mode!r}; valid: {', '.join(MODES)}")
    n_scans = len(log)
    stop = n_scans if stop is None else min(int(stop), n_scans)
    if not (0 <= start < stop):
        raise OptionError(f"empty scan range [{start}, {stop}) of a log with {n_scans} scans")
    if mode == "tracking":
        if init_pose is None:
            raise OptionError("tracking needs an initial pose (--init X,Y,THETA or a reference)")
        localizer.init_gaussian(init_pose, init_cov)
    else:
        localizer.init_uniform()
    if reference is not None:
        reference = np.asarray(reference, dtype=float)
        if reference.shape != (n_scans, 3):
            raise InputError(f"reference has shape {reference.shape}, expected ({n_scans}, 3)")
    ranges_all = log.ranges if beam_index is None else log.ranges[:, beam_index]
    ranges_all = np.ascontiguousarray(ranges_all, dtype=np.float64)
    odom = np.asarray(log.odom, dtype=np.float64)
    t0 = float(log.timestamps[start])

    monitor = ConvergenceMonitor(criteria)
    # localizers whose model runs in continuous time (RBPF-HMM's HMM prediction) get the scan time
    needs_time = bool(getattr(localizer, "needs_time", False))
    poses = np.empty((stop - start, 3))
    times_ms, cpu_ms, counts = [], [], []
    it = range(start, stop)
    if progress:
        from tqdm import tqdm

        it = tqdm(it, desc="localize", unit="scan", leave=False)
    for k, i in enumerate(it):
        tic = time.perf_counter()
        cpu0 = time.process_time()
        if needs_time:
            info = localizer.update(odom[i], ranges_all[i], t=float(log.timestamps[i]))
        else:
            info = localizer.update(odom[i], ranges_all[i])
        if info.updated:
            times_ms.append((time.perf_counter() - tic) * 1e3)
            cpu_ms.append((time.process_time() - cpu0) * 1e3)
            counts.append(localizer.particles.shape[0])
            monitor.update(float(log.timestamps[i]) - t0, localizer.cov, odom[i])
        # estimate at this scan: the last filter estimate moved by the odometry since then
        last = localizer.odom_last
        poses[k] = oplus(localizer.mean, ominus(last, odom[i]))

    ms = np.array(times_ms) if times_ms else np.array([np.nan])
    stats = {
        "mode": mode,
        "scans": int(stop - start),
        "updates": int(localizer.updates),
        "resamples": int(getattr(localizer, "resamples", 0)),
        "particles": int(localizer.particles.shape[0]),
        "beams": int(ranges_all.shape[1]),
        "update_ms_median": float(np.median(ms)),
        "update_ms_p90": float(np.percentile(ms, 90)),
        "update_ms_mean": float(np.mean(ms)),
        "update_cpu_ms_median": float(np.median(cpu_ms)) if cpu_ms else float("nan"),
        "particles_mean": float(np.mean(counts)) if counts else float(localizer.particles.shape[0]),
        "converged": bool(monitor.converged),
        "convergence_time": monitor.converged_at,
        "convergence_confirmed_time": monitor.confirmed_at,
    }
    result = RunResult(timestamps=np.asarray(log.timestamps[start:stop], dtype=float), poses=poses,
                       stats=stats, scan_index=np.arange(start, stop))
    if reference is not None:
        ref = reference[start:stop]
        have = np.all(np.isfinite(ref), axis=1)
        d, a = pose_error(poses, ref)
        d = np.where(have, d, np.nan)
        a = np.where(have, a, np.nan)
        result.errors_m, result.errors_rad = d, a
        stats["reference_poses"] = int(have.sum())
        use = have.copy()
        if mode == "global":
            if monitor.converged:
                tt = result.timestamps - t0
                use &= tt >= monitor.confirmed_at
            else:
                use[:] = False
        if have.any():
            last = int(np.flatnonzero(have)[-1])
            stats["final_error_m"] = float(d[last])
            stats["final_error_rad"] = float(a[last])
        else:
            stats["final_error_m"] = stats["final_error_rad"] = None
        if use.any():
            stats["rmse_m"] = float(math.sqrt(np.mean(d[use] ** 2)))
            stats["rmse_rad"] = float(math.sqrt(np.mean(a[use] ** 2)))
            stats["mean_error_m"] = float(np.mean(d[use]))
            stats["mean_error_rad"] = float(np.mean(a[use]))
            stats["max_error_m"] = float(np.max(d[use]))
            stats["max_error_rad"] = float(np.max(a[use]))
        else:
            for k in ("rmse_m", "rmse_rad", "mean_error_m", "mean_error_rad", "max_error_m", "max_error_rad"):
                stats[k] = None
        final_ok = (stats["final_error_m"] is not None and stats["final_error_m"] < max_error_m
                    and stats["final_error_rad"] < max_error_rad)
        if mode == "tracking":
            diverged = bool(np.any((d[have] >= max_error_m) | (a[have] >= max_error_rad)))
            stats["diverged"] = diverged
            stats["success"] = bool(use.any() and stats["mean_error_m"] < max_error_m
                                    and stats["mean_error_rad"] < max_error_rad and not diverged)
        else:
            stats["success"] = bool(monitor.converged and final_ok)
    return result

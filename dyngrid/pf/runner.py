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


def match_reference(log, ref_times, ref_poses, tol: float = 0.01, ref_ranges=None) -> np.ndarray:
    """Reference pose per scan of ``log`` (NaN rows where none within ``tol`` [s]).

    ``ref_times`` are matched against the log's ``timestamps`` (ipc) and its ``logger_timestamps`` (the
    clock of CARMEN corrected logs, printed with 6 significant digits); the clock giving more matches wins.
    Each reference pose goes to one scan: the nearest in time, or — when ``ref_ranges`` (the reference's own
    scans, e.g. those of a corrected log) are given — the scan within ``tol`` whose ranges agree best.  The
    latter matters on real logs: after 1000 s six significant digits leave 10 ms, and the raw Intel log
    has bursts of scans a millisecond apart (and timestamps that are not monotonic).
    """
    ref_times = np.asarray(ref_times, dtype=float)
    ref_poses = np.asarray(ref_poses, dtype=float)
    if ref_times.size == 0:
        raise InputError("reference has no poses")
    if ref_ranges is not None:
        ref_ranges = np.asarray(ref_ranges, dtype=float)
        if ref_ranges.ndim != 2 or ref_ranges.shape[1] != log.ranges.shape[1]:
            ref_ranges = None  # different laser: fall back to time only
    best = None
    for clock in (log.timestamps, log.logger_timestamps):
        if clock is None:
            continue
        clock = np.asarray(clock, dtype=float)
        order = np.argsort(clock, kind="stable")
        cs = clock[order]
        lo = np.searchsorted(cs, ref_times - tol, side="left")
        hi = np.searchsorted(cs, ref_times + tol, side="right")
        out = np.full((clock.size, 3), np.nan)
        taken = np.zeros(clock.size, dtype=bool)
        n = 0
        for r in np.flatnonzero(hi > lo):
            cand = order[lo[r]:hi[r]]
            cand = cand[~taken[cand]]
            if cand.size == 0:
                continue
            if ref_ranges is not None and cand.size > 1:
                score = np.max(np.abs(log.ranges[cand] - ref_ranges[r][None, :]), axis=1)
                s = int(cand[np.argmin(score)])
            else:
                s = int(cand[np.argmin(np.abs(clock[cand] - ref_times[r]))])
            out[s] = ref_poses[r]
            taken[s] = True
            n += 1
        if best is None or n > best[0]:
            best = (n, out)
    if best is None or best[0] == 0:
        raise InputError(f"no reference pose lies within {tol} s of a scan of {log.source or 'the log'} "
                         "(neither ipc nor logger timestamps match)")
    return best[1]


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


def _looks_like_tum(path) -> bool:
    from dyngrid.io.carmen import open_text

    with open_text(path) as fh:
        for raw in fh:
            s = raw.strip()
            if not s or s.startswith("#"):
                continue
            tok = s.replace(",", " ").split()
            try:
                float(tok[0])
            except ValueError:
                return False
            return len(tok) == 8
    return False


def load_reference(path, log, tol: float = 0.01, lenient: bool = False, topics=None) -> np.ndarray:
    """Reference robot pose per scan of ``log`` from ``path`` (NaN rows where none matches).

    ``path`` is a TUM file, or a CARMEN log with TRUEPOS lines (their poses, interpolated to its scans), or a
    CARMEN log with corrected poses in its laser messages (e.g. ``intel-corrected.log.gz``, whose timestamps
    are the raw log's logger timestamps), or a ROS bag read with ``topics``
    (:class:`~dyngrid.io.rosbag.BagTopics`): its truth topic, else its pose topic, at its scans; joined to
    the scans of ``log`` on timestamps (:func:`match_reference`).
    """
    from dyngrid.io.rosbag import is_rosbag

    if is_rosbag(path):
        from dyngrid.errors import InputError
        from dyngrid.io.rosbag import read_rosbag

        if topics is None or (topics.truth is None and topics.pose is None):
            raise InputError("a ROS bag as reference needs --truth-topic or --pose-topic (the poses to compare "
                             "with)", path, field="--reference")
        ref = read_rosbag(path, topics)
        poses = ref.true_pose if ref.true_pose is not None else ref.pose
        have = np.isfinite(poses).all(axis=1)
        return match_reference(log, ref.timestamps[have], poses[have], tol)
    if _looks_like_tum(path):
        from dyngrid.io.tum import read_tum

        t, p = read_tum(path)
        return match_reference(log, t, p, tol)
    from dyngrid.io.carmen import read_scanlog

    ref = read_scanlog(path, lenient=lenient)
    if ref.true_pose is not None and np.isfinite(ref.true_pose).all(axis=1).any():
        have = np.isfinite(ref.true_pose).all(axis=1)
        return match_reference(log, ref.timestamps[have], ref.true_pose[have], tol)
    return match_reference(log, ref.timestamps, ref.pose, tol, ref_ranges=ref.ranges)

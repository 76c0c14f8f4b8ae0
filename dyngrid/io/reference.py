"""Reference poses for a log: a TUM file, a CARMEN log with TRUEPOS lines or corrected poses, or a ROS bag,
told apart by their content, and joined to the log's scans on timestamps."""

from __future__ import annotations

import numpy as np

from dyngrid.errors import InputError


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

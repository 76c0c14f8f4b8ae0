"""Per-cell hit/miss sequences from logs with corrected poses, stored flat and sorted by cell.

Every beam of every scan is traced from its corrected laser pose (:mod:`dyngrid.grid.traversal`): misses in
the cells it crosses, a hit in its end cell, misses only for no-return readings.  Each cell observed by a scan
yields one record ``(scan, hit)`` — a hit if any beam of that scan ended in it — so beams of one scan crossing
the same cell near the laser are not counted as independent evidence.  Records are sorted by cell with a
stable counting sort, which keeps each cell's records in time order; ``cell_offsets`` says which records
belong to which cell.  Nothing is stored per cell but the offset: about 5 bytes per record.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from numba import njit

from dyngrid.config import NJIT
from dyngrid.errors import InputError, OptionError
from dyngrid.grid.traversal import GridGeometry, scan_observations


@dataclass(frozen=True)
class Session:
    """One log of the place: its name, scan range in the global scan table, and time span [s]."""

    name: str
    first_scan: int
    num_scans: int
    t_start: float
    t_end: float
    poses: str  # which poses were used: "true_pose" or "pose"


@dataclass(frozen=True)
class CellObservations:
    """All hit/miss records of a set of sessions on one grid.

    Attributes
    ----------
    geometry : GridGeometry
    cell_offsets : (C + 1,) int64
        Cell ``c`` (flat index) owns records ``cell_offsets[c]:cell_offsets[c + 1]``, in time order.
    scan : (M,) int32
        Global scan index of each record (into ``scan_times`` / ``scan_session``).
    hit : (M,) uint8
        1 = hit, 0 = miss.
    scan_times : (S,) float64
        Timestamp [s] of every scan, sessions in time order.
    scan_session : (S,) int32
        Session index of every scan.
    sessions : list of Session
    """

    geometry: GridGeometry
    cell_offsets: np.ndarray
    scan: np.ndarray
    hit: np.ndarray
    scan_times: np.ndarray
    scan_session: np.ndarray
    sessions: list = field(default_factory=list)

    @property
    def num_records(self) -> int:
        return int(self.scan.shape[0])

    def counts(self) -> np.ndarray:
        """Number of records per cell, ``(H, W)`` int64."""
        return np.diff(self.cell_offsets).reshape(self.geometry.shape)

    def hit_counts(self) -> np.ndarray:
        """Number of hit records per cell, ``(H, W)`` int64."""
        c = np.repeat(np.arange(self.geometry.num_cells), np.diff(self.cell_offsets))
        return np.bincount(c, weights=self.hit, minlength=self.geometry.num_cells).astype(np.int64).reshape(
            self.geometry.shape)

    def cell(self, c: int):
        """``(times [s], hits, sessions)`` of flat cell ``c``."""
        sl = slice(self.cell_offsets[c], self.cell_offsets[c + 1])
        s = self.scan[sl]
        return self.scan_times[s], self.hit[sl], self.scan_session[s]

    @property
    def last_time(self) -> float:
        """End of the data [s]: the last scan of the last session kept."""
        if self.sessions:
            return float(max(s.t_end for s in self.sessions))
        return float(self.scan_times[self.scan].max()) if self.scan.size else 0.0

    def without(self, sessions) -> "CellObservations":
        """The same records minus those of some sessions (leave-one-out without ray tracing again).

        ``sessions``: session indices or names (``Session.name``, its file name or stem).  Learning on the
        result equals learning on the remaining logs traced afresh.
        """
        drop = set()
        for item in sessions:
            for k, s in enumerate(self.sessions):
                name = str(s.name)
                base = name.replace("\\", "/").rsplit("/", 1)[-1]
                if item == k or item in (name, base, base.split(".")[0]):
                    drop.add(k)
                    break
            else:
                raise OptionError(f"no session {item!r} among {[s.name for s in self.sessions]}")
        if not drop:
            return self
        keep_scan = ~np.isin(self.scan_session, np.fromiter(drop, dtype=np.int32))
        keep = keep_scan[self.scan]
        offsets = _kept_offsets(self.cell_offsets, keep)  # kept records before each cell's start
        infos = [s for k, s in enumerate(self.sessions) if k not in drop]
        return CellObservations(self.geometry, offsets, self.scan[keep], self.hit[keep], self.scan_times,
                                self.scan_session, infos)

    @classmethod
    def from_sequences(cls, geometry: GridGeometry, cells, times, hits, sessions=None) -> "CellObservations":
        """Build from explicit records (for planted-parameter tests and synthetic data): one scan per record.

        ``cells``, ``times`` [s], ``hits`` are 1-D arrays of equal length; ``sessions`` (optional) gives
        each record's session index.
        """
        cells = np.asarray(cells, dtype=np.int64)
        times = np.asarray(times, dtype=np.float64)
        hits = np.asarray(hits, dtype=np.uint8)
        sess = np.zeros(cells.size, np.int32) if sessions is None else np.asarray(sessions, np.int32)
        order = np.argsort(times, kind="stable")
        scan_times = times[order]
        scan_session = sess[order]
        # record j of the time-ordered list is scan j
        offsets, perm = _counting_sort(cells[order], geometry.num_cells)
        scan = perm.astype(np.int32)
        hit = hits[order][perm]
        n_s = int(sess.max()) + 1 if sess.size else 0
        infos = []
        for k in range(n_s):
            idx = np.nonzero(scan_session == k)[0]
            if idx.size:
                infos.append(Session(f"session{k}", int(idx[0]), int(idx.size), float(scan_times[idx[0]]),
                                     float(scan_times[idx[-1]]), "given"))
        return cls(geometry, offsets, scan, hit, scan_times, scan_session, infos)


@njit(**NJIT)
def _kept_offsets(offsets, keep):
    """Cell offsets of the records with ``keep`` set (``offsets`` of all records), without a cumulative sum
    over every record."""
    out = np.zeros(offsets.shape[0], dtype=np.int64)
    total = 0
    for c in range(offsets.shape[0] - 1):
        out[c] = total
        for k in range(offsets[c], offsets[c + 1]):
            if keep[k]:
                total += 1
    out[offsets.shape[0] - 1] = total
    return out


@njit(**NJIT)
def _counting_sort_kernel(cells, n_cells, offsets, perm):
    counts = np.zeros(n_cells, dtype=np.int64)
    for k in range(cells.shape[0]):
        counts[cells[k]] += 1
    offsets[0] = 0
    for c in range(n_cells):
        offsets[c + 1] = offsets[c] + counts[c]
    pos = offsets[:-1].copy()
    for k in range(cells.shape[0]):
        c = cells[k]
        perm[pos[c]] = k
        pos[c] += 1


@njit(**NJIT)
def _scatter_kernel(cells, scans, hits, pos, out_scan, out_hit):
    """Second pass of a counting sort over one part of the records: each record goes to its cell's next free
    slot (``pos``), so records keep their order within a cell."""
    for k in range(cells.shape[0]):
        c = cells[k]
        j = pos[c]
        out_scan[j] = scans[k]
        out_hit[j] = hits[k]
        pos[c] = j + 1


def _sort_parts(cells_parts, scan_parts, hit_parts, n_cells: int):
    """Stable counting sort by cell of records held in parts (in time order), without joining them first:
    ``(offsets (C + 1,), scan (M,), hit (M,))``.  The parts are emptied as they are placed, so the peak memory
    is the parts plus the sorted arrays."""
    counts = np.zeros(n_cells, dtype=np.int64)
    for cp in cells_parts:
        counts += np.bincount(cp, minlength=n_cells)
    offsets = np.zeros(n_cells + 1, dtype=np.int64)
    np.cumsum(counts, out=offsets[1:])
    del counts
    total = int(offsets[-1])
    out_scan = np.empty(total, dtype=np.int32)
    out_hit = np.empty(total, dtype=np.uint8)
    pos = offsets[:-1].copy()
    while cells_parts:
        _scatter_kernel(cells_parts.pop(0), scan_parts.pop(0), hit_parts.pop(0), pos, out_scan, out_hit)
    return offsets, out_scan, out_hit


def _counting_sort(cells: np.ndarray, n_cells: int):
    """Stable sort of records by cell: ``(offsets (C+1,), perm (M,))``."""
    offsets = np.empty(n_cells + 1, dtype=np.int64)
    perm = np.empty(cells.shape[0], dtype=np.int64)
    _counting_sort_kernel(np.ascontiguousarray(cells, dtype=np.int64), n_cells, offsets, perm)
    return offsets, perm


def corrected_poses(log, poses: str = "auto"):
    """``(laser_poses (N, 3), which)`` of a log for learning: TRUEPOS (``true_pose``) or corrected ``pose``.

    ``auto`` takes TRUEPOS where the log has it, else the laser messages' poses when they differ from the
    odometry (a corrected log); a raw log (poses equal to the odometry, no TRUEPOS) is an error — learning
    from dead reckoning smears every wall.  ``pose`` trusts the log's poses as corrected.
    """
    has_true = log.true_pose is not None and np.isfinite(log.true_pose).any()
    if poses in ("true", "true_pose"):
        if not has_true:
            raise InputError("the log has no TRUEPOS poses", log.source, field="TRUEPOS")
        return log.laser_poses("true_pose"), "true_pose"
    if poses == "pose":
        return log.laser_poses("pose"), "pose"
    if poses != "auto":
        raise OptionError(f"unknown pose source {poses!r}; use auto, true or pose")
    if has_true:
        return log.laser_poses("true_pose"), "true_pose"
    if len(log) and not np.allclose(log.pose, log.odom, atol=1e-6):
        return log.laser_poses("pose"), "pose"
    raise InputError("the log has no corrected poses (no TRUEPOS lines, and its laser poses equal the raw "
                     "odometry); learn from a SLAM-corrected or simulated log, or pass --poses pose if its "
                     "poses are corrected", log.source, field="pose")


def collect_observations(logs, geometry: GridGeometry, *, poses: str = "auto", max_range: float | None = None,
                         miss_range: float = 0.0, batch: int = 256) -> CellObservations:
    """Ray trace every scan of every log (sessions of one place) into per-cell hit/miss records.

    Parameters
    ----------
    logs : list of ScanLog
        The sessions; they are put in time order and must not overlap in time (one place, one clock).
    geometry : GridGeometry
        The grid (usually the static map's).
    poses : {"auto", "true", "pose"}
        See :func:`corrected_poses`.
    max_range : float, optional
        Readings ``>=`` this [m] are no-return beams (default: each log's ``laser.max_range``).
    miss_range : float
        Metres of misses a no-return beam gives (default 0: dropouts are reported as max range, they are not
        evidence of free space).
    batch : int
        Scans traced together.

    Returns
    -------
    CellObservations
    """
    if not logs:
        raise OptionError("no logs to learn from")
    order = sorted(range(len(logs)), key=lambda i: float(logs[i].timestamps[0]) if len(logs[i]) else np.inf)
    cells_parts, scan_parts, hit_parts, times_parts, sess_parts, infos = [], [], [], [], [], []
    n_scans = 0
    prev_end, prev_name = -np.inf, None
    for si, li in enumerate(order):
        log = logs[li]
        name = log.source or f"log{li}"
        if len(log) == 0:
            raise InputError("the log has no laser scans", log.source)
        t = np.asarray(log.timestamps, dtype=np.float64)
        if np.any(np.diff(t) < 0):
            k = int(np.nonzero(np.diff(t) < 0)[0][0]) + 1
            line = int(log.lines[k]) if log.lines is not None else None
            raise InputError("scan timestamps go backwards", log.source, line=line, field="ipc_timestamp")
        if t[0] < prev_end:
            raise InputError(f"this session overlaps in time with {prev_name} (starts at {t[0]:.3f} s, "
                             f"before that one ends at {prev_end:.3f} s); sessions of one place need one clock",
                             log.source, field="ipc_timestamp")
        laser_poses, which = corrected_poses(log, poses)
        mr = float(max_range if max_range is not None else log.laser.max_range)
        angles = log.laser.angles
        ranges = np.asarray(log.ranges, dtype=np.float64)
        for lo in range(0, len(log), batch):
            hi = min(len(log), lo + batch)
            ob = scan_observations(laser_poses[lo:hi], angles, ranges[lo:hi], geometry, mr, min(miss_range, mr))
            per_scan = np.diff(ob.offsets)
            cells_parts.append(ob.cells.astype(np.int32))  # MAX_GRID_CELLS < 2**31
            scan_parts.append(np.repeat(np.arange(n_scans + lo, n_scans + hi, dtype=np.int32), per_scan))
            hit_parts.append(ob.hit)
        times_parts.append(t)
        sess_parts.append(np.full(len(log), si, dtype=np.int32))
        infos.append(Session(name, n_scans, len(log), float(t[0]), float(t[-1]), which))
        n_scans += len(log)
        prev_end, prev_name = float(t[-1]), name
    offsets, scan, hit = _sort_parts(cells_parts, scan_parts, hit_parts, geometry.num_cells)
    return CellObservations(geometry, offsets, scan, hit, np.concatenate(times_parts),
                            np.concatenate(sess_parts), infos)

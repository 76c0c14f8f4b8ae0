"""Occupancy grid mapping with known poses, in log-odds (*Probabilistic Robotics*, Table 9.1).

For every scan and every cell in its perceptual field (the cells its beams cross, see
:mod:`dyngrid.grid.traversal`), the log-odds are updated once per scan::

    l_{t,i} = l_{t-1,i} + inverse_sensor_model(m_i, x_t, z_t) - l_0            (PR Table 9.1, line 4)

with the inverse sensor model of PR Table 9.2 reduced to its two values: ``l_occ`` in the end cell of a beam
(the cell containing the end point, i.e. ``|r - z_k| < α/2`` with α one cell), ``l_free`` in the cells the beam
crosses before it.  Where beams of one scan disagree about a cell, the hit wins (a wall grazed by one beam and
hit by another is a wall).  No-return (max-range) readings free the first ``miss_range`` metres of their beam.
Departure from the book: the log-odds are clamped to ``[l_min, l_max]`` after every update, so a cell that was
seen free ten thousand times can still become occupied when a door closes (ROS ``octomap``'s clamping).

Cells never observed stay unknown (``NaN`` in the resulting :class:`~dyngrid.grid.GridMap`).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numba import njit

from dyngrid.config import NJIT
from dyngrid.errors import InputError, OptionError
from dyngrid.grid.gridmap import GridMap
from dyngrid.grid.traversal import GridGeometry, scan_observations

POSE_SOURCES = ("pose", "true_pose", "odom")


@dataclass(frozen=True)
class MappingOptions:
    """Options of log-odds mapping.

    Parameters
    ----------
    resolution : float
        Cell side [m].
    l_occ, l_free, l_0 : float
        Log-odds of the inverse sensor model for a hit / a miss, and the prior log-odds (PR Table 9.1).
        Defaults: P(occ | hit) = 0.7, P(occ | miss) = 0.4 (as ROS ``octomap``), prior 0.5.
    l_min, l_max : float
        Clamping bounds of the log-odds (P ≈ 0.12 and 0.97, octomap's defaults).
    max_range : float or None
        Readings ``>= max_range`` [m] are no-return beams (default: the log's ``laser.max_range``).
    miss_range : float
        How far [m] a no-return beam frees space (default 0: not at all).  In real indoor logs most
        no-return readings leave through windows, glass and open doors; freeing along them paints free
        space outside the building (``--miss-range 20`` on the Intel log shows it).  Simulated logs whose
        no-return beams really cross open space want a positive value.
    margin : float
        Margin [m] around everything observed when the bounds are automatic.
    batch : int
        Scans ray traced together (bounds the memory of the per-scan observation arrays).
    """

    resolution: float = 0.05
    l_occ: float = float(np.log(0.7 / 0.3))
    l_free: float = float(np.log(0.4 / 0.6))
    l_0: float = 0.0
    l_min: float = -2.0
    l_max: float = 3.5
    max_range: float | None = None
    miss_range: float = 0.0
    margin: float = 1.0
    batch: int = 256

    def __post_init__(self):
        if not (self.resolution > 0 and np.isfinite(self.resolution)):
            raise OptionError(f"resolution must be a positive number of metres, got {self.resolution!r}")
        if not (self.l_occ > self.l_0 > self.l_free):
            raise OptionError("need l_free < l_0 < l_occ for the inverse sensor model")
        if not (self.l_min < self.l_max):
            raise OptionError("need l_min < l_max")
        if self.max_range is not None and not self.max_range > 0:
            raise OptionError(f"max_range must be positive, got {self.max_range!r}")
        if not self.miss_range >= 0:
            raise OptionError(f"miss_range must be >= 0, got {self.miss_range!r}")
        if not (self.margin >= 0 and np.isfinite(self.margin)):
            raise OptionError(f"margin must be a finite number >= 0 [m], got {self.margin!r}")
        if self.batch < 1:
            raise OptionError("batch must be >= 1")


@njit(**NJIT)
def _apply_logodds(logodds, seen, cells, hit, l_occ, l_free, l_0, l_min, l_max):
    """PR Table 9.1 line 4 with clamping, for a batch of (cell, hit) observations in scan order."""
    for k in range(cells.shape[0]):
        c = cells[k]
        v = logodds[c] + (l_occ if hit[k] else l_free) - l_0
        if v < l_min:
            v = l_min
        elif v > l_max:
            v = l_max
        logodds[c] = v
        seen[c] = True


def select_poses(log, poses: str) -> np.ndarray:
    """World laser poses ``(N, 3)`` of a :class:`~dyngrid.io.scanlog.ScanLog` from ``pose`` (corrected logs),
    ``true_pose`` (simulated logs, TRUEPOS) or ``odom``; raises :class:`InputError` if the log has none."""
    if poses == "true":
        poses = "true_pose"
    if poses not in POSE_SOURCES:
        raise OptionError(f"unknown pose source {poses!r}; use one of pose, true, odom")
    if poses == "true_pose" and (log.true_pose is None or not np.isfinite(log.true_pose).any()):
        raise InputError("the log has no TRUEPOS poses (use --poses pose for a corrected log)", log.source,
                         field="TRUEPOS")
    return log.laser_poses(poses)


def auto_geometry(laser_poses, angles, ranges, resolution, max_range, miss_range, margin) -> GridGeometry:
    """Bounds of everything the scans observe (laser positions, hit points, ends of the no-return misses),
    grown by ``margin`` [m] and snapped to the resolution."""
    ok = np.isfinite(laser_poses).all(axis=1)
    p = laser_poses[ok]
    z = ranges[ok]
    if p.shape[0] == 0:
        raise InputError("no scan has a finite pose")
    good = np.isfinite(z) & (z > 0)
    reach = np.where(z >= max_range, miss_range, z)
    reach = np.where(good, reach, 0.0)
    th = p[:, 2:3] + angles[None, :]
    ex = p[:, 0:1] + reach * np.cos(th)
    ey = p[:, 1:2] + reach * np.sin(th)
    xmin = min(ex.min(), p[:, 0].min()) - margin
    xmax = max(ex.max(), p[:, 0].max()) + margin
    ymin = min(ey.min(), p[:, 1].min()) - margin
    ymax = max(ey.max(), p[:, 1].max()) + margin
    from dyngrid.limits import MAX_GRID_CELLS

    with np.errstate(over="ignore", invalid="ignore"):
        ox = np.floor(xmin / resolution) * resolution
        oy = np.floor(ymin / resolution) * resolution
        wf = np.ceil((xmax - ox) / resolution)
        hf = np.ceil((ymax - oy) / resolution)
    if not (np.isfinite(wf) and np.isfinite(hf) and wf * hf <= MAX_GRID_CELLS):
        raise OptionError(f"the map would have {wf:g} × {hf:g} cells, more than {MAX_GRID_CELLS:,} "
                          "(dyngrid.limits.MAX_GRID_CELLS); use a coarser resolution, a smaller margin or a "
                          "smaller max/miss range")
    w, h = int(wf), int(hf)
    return GridGeometry(w, h, float(resolution), float(ox), float(oy))


def logodds_to_prob(logodds: np.ndarray, seen: np.ndarray) -> np.ndarray:
    """P(occupied) = 1 − 1 / (1 + exp(l)) (PR eq. 9.7), ``NaN`` where never seen; float32."""
    from scipy.special import expit

    p = expit(logodds)  # the same, without overflow for unclamped log-odds
    p = np.where(seen, p, np.nan)
    return p.astype(np.float32)


def build_occupancy_map(log, poses: str = "pose", options: MappingOptions | None = None,
                        geometry: GridGeometry | None = None, progress=None) -> GridMap:
    """Log-odds occupancy grid of a log with known poses (PR Table 9.1).

    Parameters
    ----------
    log : ScanLog
    poses : {"pose", "true_pose", "true", "odom"}
        Which poses to trust: ``pose`` for SLAM-corrected logs, ``true_pose`` (TRUEPOS) for simulated ones.
        Scans whose pose has NaN (no TRUEPOS near them) are skipped.
    options : MappingOptions
    geometry : GridGeometry, optional
        Fixed grid; default: automatic bounds with ``options.margin``.
    progress : callable, optional
        Called with the number of scans done after each batch.

    Returns
    -------
    GridMap
        ``prob`` from the clamped log-odds, ``NaN`` for never-observed cells.
    """
    opt = options or MappingOptions()
    laser_poses = select_poses(log, poses)
    angles = log.laser.angles
    ranges = np.asarray(log.ranges, dtype=np.float64)
    max_range = float(opt.max_range if opt.max_range is not None else log.laser.max_range)
    miss_range = min(float(opt.miss_range), max_range)
    if geometry is None:
        geometry = auto_geometry(laser_poses, angles, ranges, opt.resolution, max_range, miss_range,
                                 opt.margin)
    g = geometry
    logodds = np.full(g.num_cells, opt.l_0, dtype=np.float64)
    seen = np.zeros(g.num_cells, dtype=np.bool_)
    integrate_scans(logodds, seen, laser_poses, angles, ranges, g, opt, max_range, miss_range, progress)
    prob = logodds_to_prob(logodds, seen).reshape(g.height, g.width)
    return GridMap(prob, g.resolution, (g.origin_x, g.origin_y, 0.0))


def integrate_scans(logodds, seen, laser_poses, angles, ranges, geometry: GridGeometry, options: MappingOptions,
                    max_range: float, miss_range: float, progress=None) -> None:
    """Add scans to the flat log-odds ``logodds`` and ``seen`` flags of ``geometry``'s cells, in place (PR
    Table 9.1, clamped as ``options`` says), ``options.batch`` scans at a time; ``progress`` gets the number of
    scans done after each batch.  Scans whose pose has NaN are skipped."""
    n = laser_poses.shape[0]
    for lo in range(0, n, options.batch):
        hi = min(n, lo + options.batch)
        obs = scan_observations(laser_poses[lo:hi], angles, ranges[lo:hi], geometry, max_range, miss_range)
        _apply_logodds(logodds, seen, obs.cells, obs.hit, options.l_occ, options.l_free, options.l_0,
                       options.l_min, options.l_max)
        if progress is not None:
            progress(hi)

"""Cells a laser beam passes: exact grid traversal for mapping and for the HMM's hit/miss observations.

The traversal is Amanatides & Woo (1987), "A fast voxel traversal algorithm for ray tracing": it visits
*every* cell the segment from the laser to the end point crosses (4-connected, no corner cutting), unlike
Bresenham, which visits one cell per column and skips cells the beam clips.  Which cells count is stated
once here and used by every caller:

* a beam with range ``z < max_range`` gives a **miss** in every cell it crosses before its end cell and a
  **hit** in the end cell (the cell containing the end point);
* a beam with ``z >= max_range`` ("no return") gives **misses only**, along its first ``miss_range`` metres
  (end cell included), and no hit;
* beams with a non-finite or non-positive range, or from a pose with NaN, give nothing;
* cells outside the grid are never reported; a beam that starts outside the grid is clipped to it
  (Liang–Barsky) and traced from where it enters.

Ties (the beam passing exactly through a cell corner) step along x first: of the two diagonal neighbours
only the one on the x side is visited, as in Amanatides–Woo.

Cells are flat indices ``iy * width + ix`` (row 0 = smallest y, as :class:`dyngrid.grid.GridMap`).
Everything is written into preallocated flat arrays (counts → offsets → fill), no Python object per cell.

References
----------
J. Amanatides, A. Woo, "A fast voxel traversal algorithm for ray tracing", Eurographics 1987.
S. Thrun, W. Burgard, D. Fox, *Probabilistic Robotics*, 2005, sec. 9.2 (the inverse sensor model's
"cells in the perceptual field").
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numba import njit, prange

from dyngrid.config import NJIT, NJIT_PARALLEL


# ---------------------------------------------------------------------------------------------- geometry
@dataclass(frozen=True)
class GridGeometry:
    """Where a grid lies: ``width × height`` cells of ``resolution`` [m], lower-left corner at ``origin``.

    Only the origin's x and y matter for the cell arithmetic (as map_server and AMCL, the yaw is ignored).
    """

    width: int
    height: int
    resolution: float
    origin_x: float = 0.0
    origin_y: float = 0.0

    @classmethod
    def of(cls, gridmap) -> "GridGeometry":
        """Geometry of a :class:`~dyngrid.grid.GridMap` (or anything with ``shape``, ``resolution``,
        ``origin``)."""
        h, w = gridmap.shape
        return cls(int(w), int(h), float(gridmap.resolution), float(gridmap.origin[0]),
                   float(gridmap.origin[1]))

    @property
    def shape(self) -> tuple[int, int]:
        return (self.height, self.width)

    @property
    def num_cells(self) -> int:
        return self.width * self.height


# ------------------------------------------------------------------------------------------------ kernels
@njit(**NJIT)
def clip_to_box(gx0: float, gy0: float, gx1: float, gy1: float, width: float, height: float):
    """Liang–Barsky clip of the segment ``p0 → p1`` (cell units) to ``[0, width] × [0, height]``.

    Returns ``(inside, t_in, t_out)`` with the parameters in ``[0, 1]`` of the clipped part.
    """
    t_in = 0.0
    t_out = 1.0
    dx = gx1 - gx0
    dy = gy1 - gy0
    for k in range(4):
        if k == 0:
            p, q = -dx, gx0
        elif k == 1:
            p, q = dx, width - gx0
        elif k == 2:
            p, q = -dy, gy0
        else:
            p, q = dy, height - gy0
        if p == 0.0:
            if q < 0.0:
                return False, 0.0, 0.0
        else:
            r = q / p
            if p < 0.0:
                if r > t_out:
                    return False, 0.0, 0.0
                if r > t_in:
                    t_in = r
            else:
                if r < t_in:
                    return False, 0.0, 0.0
                if r < t_out:
                    t_out = r
    return True, t_in, t_out


@njit(**NJIT)
def walk_cells(gx0: float, gy0: float, gx1: float, gy1: float, width: int, height: int,
               include_end: bool, out: np.ndarray, pos: int, write: bool) -> int:
    """Amanatides–Woo walk from ``p0`` to ``p1`` (coordinates in cell units, origin at cell (0, 0)'s corner).

    Visits the in-grid cells the segment crosses, in order from ``p0``, up to the cell containing ``p1``
    (visited only when ``include_end``).  When ``write`` the flat indices go to ``out[pos:pos + n]``.

    Returns
    -------
    n : int
        Number of cells visited.
    """
    inside, t_in, t_out = clip_to_box(gx0, gy0, gx1, gy1, float(width), float(height))
    if not inside or t_out <= t_in:
        return 0
    clipped_end = t_out < 1.0
    dx = gx1 - gx0
    dy = gy1 - gy0
    ix_end = int(np.floor(gx1))
    iy_end = int(np.floor(gy1))
    sx = gx0 + t_in * dx
    sy = gy0 + t_in * dy
    ix = int(np.floor(sx))
    iy = int(np.floor(sy))
    # a clipped start lies on the box boundary: pull it into the grid
    if ix < 0:
        ix = 0
    elif ix >= width:
        ix = width - 1
    if iy < 0:
        iy = 0
    elif iy >= height:
        iy = height - 1
    step_x = 1 if dx > 0.0 else -1
    step_y = 1 if dy > 0.0 else -1
    inf = np.inf
    if dx != 0.0:
        t_dx = abs(1.0 / dx)
        t_mx = ((ix + 1 - gx0) / dx) if dx > 0.0 else ((ix - gx0) / dx)
    else:
        t_dx = inf
        t_mx = inf
    if dy != 0.0:
        t_dy = abs(1.0 / dy)
        t_my = ((iy + 1 - gy0) / dy) if dy > 0.0 else ((iy - gy0) / dy)
    else:
        t_dy = inf
        t_my = inf
    n = 0
    while True:
        if ix < 0 or ix >= width or iy < 0 or iy >= height:
            break
        at_end = ix == ix_end and iy == iy_end
        if at_end and not include_end:
            break
        if write:
            out[pos + n] = iy * width + ix
        n += 1
        if at_end:
            break
        # the end point lies off the grid: stop where the clipped segment ends (this only matters when the
        # segment merely touches the grid's edge; otherwise the walk leaves the grid there anyway)
        if clipped_end and min(t_mx, t_my) > t_out + 1e-9:
            break
        # choose the axis; force it when the other coordinate already equals the end cell's, so rounding
        # can never step past the end cell (the walk takes exactly |Δix| + |Δiy| steps to reach it)
        if ix == ix_end:
            go_x = False
        elif iy == iy_end:
            go_x = True
        else:
            go_x = t_mx <= t_my
        # a step that cannot approach the end cell only happens for segments lying on the grid's edge
        # (the start cell was pulled into the grid): the walk is over
        if go_x:
            if (ix_end - ix) * step_x <= 0:
                break
            ix += step_x
            t_mx += t_dx
        else:
            if (iy_end - iy) * step_y <= 0:
                break
            iy += step_y
            t_my += t_dy
    return n


@njit(**NJIT)
def beam_cells(x: float, y: float, theta: float, z: float, max_range: float, miss_range: float,
               ox: float, oy: float, inv_res: float, width: int, height: int,
               out: np.ndarray, pos: int, write: bool):
    """Miss cells and hit cell of one beam from laser pose ``(x, y, theta)`` with range ``z`` [m].

    Returns ``(n_miss, hit)``: the number of miss cells (written to ``out[pos:]`` when ``write``) and the
    flat index of the hit cell (``-1`` for none: max-range beam, end point off the grid, invalid input).
    """
    if not (np.isfinite(z) and z > 0.0 and np.isfinite(x) and np.isfinite(y) and np.isfinite(theta)):
        return 0, -1
    c = np.cos(theta)
    s = np.sin(theta)
    gx0 = (x - ox) * inv_res
    gy0 = (y - oy) * inv_res
    if z >= max_range:
        if miss_range <= 0.0:
            return 0, -1
        gx1 = (x + miss_range * c - ox) * inv_res
        gy1 = (y + miss_range * s - oy) * inv_res
        n = walk_cells(gx0, gy0, gx1, gy1, width, height, True, out, pos, write)
        return n, -1
    gx1 = (x + z * c - ox) * inv_res
    gy1 = (y + z * s - oy) * inv_res
    n = walk_cells(gx0, gy0, gx1, gy1, width, height, False, out, pos, write)
    hx = int(np.floor(gx1))
    hy = int(np.floor(gy1))
    hit = -1
    if 0 <= hx < width and 0 <= hy < height:
        hit = hy * width + hx
    return n, hit


@njit(**NJIT)
def beam_hit_cell(x: float, y: float, theta: float, z: float, max_range: float, ox: float, oy: float,
                  inv_res: float, width: int, height: int) -> int:
    """Flat index of the hit cell of one beam (``-1``: none), without walking the beam."""
    if not (np.isfinite(z) and z > 0.0 and z < max_range and np.isfinite(x) and np.isfinite(y)
            and np.isfinite(theta)):
        return -1
    hx = int(np.floor((x + z * np.cos(theta) - ox) * inv_res))
    hy = int(np.floor((y + z * np.sin(theta) - oy) * inv_res))
    if 0 <= hx < width and 0 <= hy < height:
        return hy * width + hx
    return -1


@njit(**NJIT_PARALLEL)
def _count_beams(poses, angles, ranges, max_range, miss_range, ox, oy, inv_res, width, height,
                 counts, hits):
    dummy = np.empty(0, dtype=np.int64)
    n_scans, n_beams = ranges.shape
    for i in prange(n_scans):
        for b in range(n_beams):
            n, h = beam_cells(poses[i, 0], poses[i, 1], poses[i, 2] + angles[b], ranges[i, b],
                              max_range, miss_range, ox, oy, inv_res, width, height, dummy, 0, False)
            counts[i * n_beams + b] = n
            hits[i, b] = h


@njit(**NJIT_PARALLEL)
def _fill_beams(poses, angles, ranges, max_range, miss_range, ox, oy, inv_res, width, height,
                offsets, out):
    n_scans, n_beams = ranges.shape
    for i in prange(n_scans):
        for b in range(n_beams):
            beam_cells(poses[i, 0], poses[i, 1], poses[i, 2] + angles[b], ranges[i, b],
                       max_range, miss_range, ox, oy, inv_res, width, height, out,
                       offsets[i * n_beams + b], True)


@njit(**NJIT)
def _scan_unique(pose, angles, z_row, max_range, miss_range, ox, oy, inv_res, width, height,
                 stamp, hitstamp, tag, buf, out_cells, out_hit, pos, write):
    """Unique observed cells of one scan (a hit anywhere in the scan wins over misses of other beams).

    ``stamp``/``hitstamp`` are grid-sized int64 scratch arrays; ``tag`` is a value never used before on
    them (so no reset is needed between scans).  Returns the number of unique cells.
    """
    n_beams = z_row.shape[0]
    # hits first, so a cell that is the end point of one beam and crossed by another counts as a hit
    for b in range(n_beams):
        h = beam_hit_cell(pose[0], pose[1], pose[2] + angles[b], z_row[b], max_range, ox, oy, inv_res,
                          width, height)
        if h >= 0:
            hitstamp[h] = tag
    n = 0
    for b in range(n_beams):
        m, h = beam_cells(pose[0], pose[1], pose[2] + angles[b], z_row[b], max_range, miss_range,
                          ox, oy, inv_res, width, height, buf, 0, True)
        for k in range(m):
            c = buf[k]
            if stamp[c] != tag and hitstamp[c] != tag:
                stamp[c] = tag
                if write:
                    out_cells[pos + n] = c
                    out_hit[pos + n] = 0
                n += 1
        if h >= 0 and stamp[h] != tag:
            stamp[h] = tag
            if write:
                out_cells[pos + n] = h
                out_hit[pos + n] = 1
            n += 1
    return n


@njit(**NJIT_PARALLEL)
def _scans_unique(poses, angles, ranges, max_range, miss_range, ox, oy, inv_res, width, height,
                  n_chunks, buf_len, offsets, out_cells, out_hit, write, counts):
    n_scans = ranges.shape[0]
    n_cells = width * height
    per = (n_scans + n_chunks - 1) // n_chunks
    for ch in prange(n_chunks):
        stamp = np.full(n_cells, -1, dtype=np.int64)
        hitstamp = np.full(n_cells, -1, dtype=np.int64)
        buf = np.empty(buf_len, dtype=np.int64)
        lo = ch * per
        hi = min(n_scans, lo + per)
        for i in range(lo, hi):
            pos = offsets[i] if write else 0
            n = _scan_unique(poses[i], angles, ranges[i], max_range, miss_range, ox, oy, inv_res,
                             width, height, stamp, hitstamp, i, buf, out_cells, out_hit, pos, write)
            if not write:
                counts[i] = n


# ------------------------------------------------------------------------------------------------ fronts
@dataclass(frozen=True)
class BeamTraces:
    """Cells of every beam of a batch of scans, in flat arrays.

    Attributes
    ----------
    miss_cells : (M,) int64
        Flat cell indices of all misses, beam after beam, each beam's cells in order from the laser.
    offsets : (N·B + 1,) int64
        Beam ``k = i·B + b`` (scan ``i``, beam ``b``) owns ``miss_cells[offsets[k]:offsets[k + 1]]``.
    hit_cells : (N, B) int64
        Flat index of each beam's hit cell, ``-1`` where there is none.
    geometry : GridGeometry
    """

    miss_cells: np.ndarray
    offsets: np.ndarray
    hit_cells: np.ndarray
    geometry: GridGeometry

    def beam(self, i: int, b: int) -> np.ndarray:
        """Miss cells of beam ``b`` of scan ``i``."""
        k = i * self.hit_cells.shape[1] + b
        return self.miss_cells[self.offsets[k]:self.offsets[k + 1]]


@dataclass(frozen=True)
class ScanObservations:
    """Per scan, the unique cells observed and whether each was a hit (1) or a miss (0).

    Attributes
    ----------
    cells : (M,) int64
        Flat cell indices.
    hit : (M,) uint8
        1 = hit (end cell of some beam of that scan), 0 = miss (crossed, never an end cell in that scan).
    offsets : (N + 1,) int64
        Scan ``i`` owns ``cells[offsets[i]:offsets[i + 1]]``.
    geometry : GridGeometry
    """

    cells: np.ndarray
    hit: np.ndarray
    offsets: np.ndarray
    geometry: GridGeometry


def _check_inputs(laser_poses, angles, ranges, max_range, miss_range):
    poses = np.ascontiguousarray(laser_poses, dtype=np.float64)
    ang = np.ascontiguousarray(angles, dtype=np.float64)
    z = np.ascontiguousarray(ranges, dtype=np.float64)
    if poses.ndim != 2 or poses.shape[1] != 3:
        raise ValueError(f"laser_poses must have shape (N, 3), got {poses.shape}")
    if ang.ndim != 1:
        raise ValueError(f"angles must have shape (B,), got {ang.shape}")
    if z.ndim != 2 or z.shape != (poses.shape[0], ang.shape[0]):
        raise ValueError(f"ranges must have shape (N, B) = {(poses.shape[0], ang.shape[0])}, got {z.shape}")
    if not (max_range > 0):
        raise ValueError(f"max_range must be positive, got {max_range!r}")
    mr = max_range if miss_range is None else float(miss_range)
    if not (mr >= 0):
        raise ValueError(f"miss_range must be >= 0, got {miss_range!r}")
    return poses, ang, z, float(max_range), float(mr)


def _max_walk_len(geom: GridGeometry, max_range: float, miss_range: float) -> int:
    # a walk crosses at most |Δix| + |Δiy| + 1 cells, and never more than the grid's width + height
    reach = max(max_range, miss_range) / geom.resolution
    return int(min(2.0 * reach + 3.0, geom.width + geom.height + 2))


def trace_beams(laser_poses, angles, ranges, geometry: GridGeometry, max_range: float,
                miss_range: float | None = None) -> BeamTraces:
    """Trace every beam of a batch of scans (Amanatides–Woo), beam by beam.

    Parameters
    ----------
    laser_poses : (N, 3) array
        World pose of the laser at each scan ``(x [m], y [m], theta [rad])``.
    angles : (B,) array
        Beam bearings in the laser frame [rad].
    ranges : (N, B) array
        Measured ranges [m].
    geometry : GridGeometry
    max_range : float
        Readings ``>= max_range`` [m] are "no return": misses only.
    miss_range : float, optional
        Length [m] of the misses a no-return beam gives (default ``max_range``).

    Returns
    -------
    BeamTraces
    """
    poses, ang, z, max_range, miss_range = _check_inputs(laser_poses, angles, ranges, max_range, miss_range)
    g = geometry
    n, nb = z.shape
    counts = np.zeros(n * nb, dtype=np.int64)
    hits = np.full((n, nb), -1, dtype=np.int64)
    args = (max_range, miss_range, g.origin_x, g.origin_y, 1.0 / g.resolution, g.width, g.height)
    _count_beams(poses, ang, z, *args, counts, hits)
    offsets = np.zeros(n * nb + 1, dtype=np.int64)
    np.cumsum(counts, out=offsets[1:])
    out = np.empty(int(offsets[-1]), dtype=np.int64)
    _fill_beams(poses, ang, z, *args, offsets, out)
    return BeamTraces(out, offsets, hits, g)


def scan_observations(laser_poses, angles, ranges, geometry: GridGeometry, max_range: float,
                      miss_range: float | None = None, n_chunks: int | None = None) -> ScanObservations:
    """Per scan, each observed cell once: a hit if it is the end cell of any beam of the scan, else a miss.

    One observation per cell per scan is what the inverse sensor model of *Probabilistic Robotics*
    Table 9.1 and the per-cell HMM consume: beams of one scan crossing the same cell near the laser are not
    independent evidence.  Arguments as :func:`trace_beams`; ``n_chunks`` splits the scans among threads
    (each chunk keeps two grid-sized scratch arrays).

    Returns
    -------
    ScanObservations
    """
    poses, ang, z, max_range, miss_range = _check_inputs(laser_poses, angles, ranges, max_range, miss_range)
    g = geometry
    n = z.shape[0]
    if n_chunks is None:
        import numba

        n_chunks = numba.get_num_threads()
    n_chunks = int(max(1, min(n_chunks, n)))
    buf_len = _max_walk_len(g, max_range, miss_range)
    args = (max_range, miss_range, g.origin_x, g.origin_y, 1.0 / g.resolution, g.width, g.height,
            n_chunks, buf_len)
    counts = np.zeros(max(n, 1), dtype=np.int64)
    dummy_c = np.empty(0, dtype=np.int64)
    dummy_h = np.empty(0, dtype=np.uint8)
    offsets = np.zeros(n + 1, dtype=np.int64)
    if n == 0:
        return ScanObservations(dummy_c, dummy_h, offsets, g)
    _scans_unique(poses, ang, z, *args, offsets, dummy_c, dummy_h, False, counts)
    np.cumsum(counts[:n], out=offsets[1:])
    cells = np.empty(int(offsets[-1]), dtype=np.int64)
    hit = np.empty(int(offsets[-1]), dtype=np.uint8)
    _scans_unique(poses, ang, z, *args, offsets, cells, hit, True, counts)
    return ScanObservations(cells, hit, offsets, g)

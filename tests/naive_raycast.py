"""Slow, obviously correct ray casting for testing :mod:`dyngrid.grid.raycast`.

Independent of the cell-by-cell traversal: intersect the ray with *every* occupied cell square at once by the
slab method (Kay & Kajiya 1986) and take the nearest entry.  Convention (same as the module docstring):

* start cell ``(floor(gy), floor(gx))`` occupied → 0; start outside the map → ``max_range``;
* a cell is hit when the ray runs through it over a parameter interval ``(max(t_in, 0), t_out)`` longer than
  ``tie_eps`` cells (corner-only touches do not count);
* the range is the entry parameter of the nearest hit cell × resolution, clipped to ``max_range``; no hit →
  ``max_range``.
"""

from __future__ import annotations

import math

import numpy as np

TIE_EPS = 1e-9


def _slab(lo, g, d):
    """Parameter interval where ``g + t·d`` lies in ``[lo, lo+1)`` (vectorised over ``lo``)."""
    lo = np.asarray(lo, dtype=float)
    if d != 0.0:
        with np.errstate(over="ignore"):  # |d| ~ 1e-300 gives ±inf: the slab is then never left
            t1 = (lo - g) / d
            t2 = (lo + 1.0 - g) / d
        return np.minimum(t1, t2), np.maximum(t1, t2)
    inside = (lo <= g) & (g < lo + 1.0)
    return np.where(inside, -np.inf, np.inf), np.where(inside, np.inf, -np.inf)


def naive_cast(occupied, origin, resolution, max_range, x, y, c, s, tie_eps=TIE_EPS) -> float:
    """Expected range [m] of one ray from world ``(x, y)`` [m] along unit direction ``(c, s)``."""
    occ = np.asarray(occupied, dtype=bool)
    h, w = occ.shape
    gx = (x - origin[0]) * (1.0 / resolution)
    gy = (y - origin[1]) * (1.0 / resolution)
    if not (0.0 <= gx < w and 0.0 <= gy < h):
        return float(max_range)
    if occ[int(math.floor(gy)), int(math.floor(gx))]:
        return 0.0
    iy, ix = np.nonzero(occ)
    if ix.size == 0:
        return float(max_range)
    xlo, xhi = _slab(ix, gx, c)
    ylo, yhi = _slab(iy, gy, s)
    t_in = np.maximum(np.maximum(xlo, ylo), 0.0)
    t_out = np.minimum(xhi, yhi)
    hit = (t_out - t_in) > tie_eps
    if not hit.any():
        return float(max_range)
    t = float(t_in[hit].min())
    max_t = max_range * (1.0 / resolution)
    if t >= max_t:
        return float(max_range)
    return min(t * resolution, float(max_range))


def naive_cast_all(occupied, origin, resolution, max_range, poses, angles) -> np.ndarray:
    """(N, B) expected ranges; directions built as the kernels do (cos θ cos α − sin θ sin α, ...)."""
    poses = np.atleast_2d(np.asarray(poses, dtype=float))
    angles = np.asarray(angles, dtype=float)
    out = np.empty((poses.shape[0], angles.shape[0]))
    for i, (x, y, th) in enumerate(poses):
        ct, st = math.cos(th), math.sin(th)
        for j, a in enumerate(angles):
            ca, sa = math.cos(a), math.sin(a)
            c = ct * ca - st * sa
            s = st * ca + ct * sa
            out[i, j] = naive_cast(occupied, origin, resolution, max_range, x, y, c, s)
    return out


def sampled_cast(occupied, origin, resolution, max_range, x, y, c, s, step=1e-3) -> float:
    """Cruder cross-check: first sample (every ``step`` cells) inside an occupied cell, in metres.

    Agrees with :func:`naive_cast` to within ``step·resolution`` except for rays that only clip a corner.
    """
    occ = np.asarray(occupied, dtype=bool)
    h, w = occ.shape
    gx = (x - origin[0]) / resolution
    gy = (y - origin[1]) / resolution
    max_t = max_range / resolution
    t = np.arange(0.0, max_t, step)
    px = gx + t * c
    py = gy + t * s
    inside = (px >= 0) & (px < w) & (py >= 0) & (py < h)
    if not inside[0]:
        return float(max_range)
    first_out = np.argmin(inside) if not inside.all() else t.size
    ix = np.floor(px[:first_out]).astype(int)
    iy = np.floor(py[:first_out]).astype(int)
    hits = np.flatnonzero(occ[iy, ix])
    if hits.size == 0:
        return float(max_range)
    return float(t[hits[0]] * resolution)

"""Ray casting on occupancy grids: exact grid traversal, exact sphere tracing, approximate marching.

Convention (all methods, and the oracle ``tests/naive_raycast.py``)
-------------------------------------------------------------------
A ray starts at world point ``p0 = (x, y)`` [m] and runs along the unit direction ``u = (cos φ, sin φ)``.
Cell ``(iy, ix)`` is the square ``[ox + ix·r, ox + (ix+1)·r) × [oy + iy·r, oy + (iy+1)·r)``
(see :class:`dyngrid.grid.GridMap`).  The expected range is

    ẑ = min( max_range,  inf{ t ≥ 0 : p0 + t·u lies in an occupied cell the ray *enters* } )

i.e. the distance [m] from ``p0`` to the **entry point of the first occupied cell** crossed, where a cell
counts as crossed when the ray runs through its interior over a parameter interval longer than
``TIE_EPS`` cells (a ray through a cell's corner only, within that tolerance, does not hit it: corner ties
step diagonally).  Further:

* the start cell is ``(floor(gy), floor(gx))``; if it is occupied, ẑ = 0;
* a start point outside the map, a ray that leaves the map before hitting, or ẑ ≥ ``max_range``
  all give exactly ``max_range``.

Methods
-------
``"dda"``
    Amanatides & Woo (1987), "A fast voxel traversal algorithm for ray tracing", Eurographics: visit the
    cells along the ray in order; every boundary crossing ``t = (b − g)/u`` is computed directly from the
    integer boundary ``b`` (no accumulated ``tMax += tDelta`` drift).
``"exact"`` (default)
    The same traversal, but in free space it jumps ahead by the conservative free radius of the current
    cell (:func:`dyngrid.grid.distance.skip_field`: the exact distance from the cell's square to the
    nearest occupied square, rounded down to quarter cells) — sphere tracing (Hart 1996) — and falls back to the Amanatides–Woo steps near
    obstacles.  Because a jump never passes an occupied cell and the final crossing is computed by the same
    boundary formula, the result is *bit-identical* to ``"dda"`` (tested).  All beams of a pose go through
    :func:`cast_fan_exact`: four rays in flight at once, each move (jump or step) chosen without a branch;
    free radii stop short of the map's edge (:func:`edge_radius`), so a jump needs no bounds test.
``"march"``
    Plain sphere tracing (as range_libc's ``RayMarching``): step by ``max(D − √2, 1)`` cells, ``D`` the
    centre-to-centre distance of the current cell, until the point stands in an occupied cell.
    Approximate: it overshoots the entry point by up to about one cell, and the unit steps near obstacles
    may clip through the corner of an obstacle (then the error is large; rare).

Kernels take only arrays and scalars (``occ`` uint8 (H, W) with 1 = occupied, ``skip`` uint8 (H, W),
``geom`` = float64 ``[origin_x, origin_y, resolution, max_range]``), so a caller with its own occupancy
(e.g. a particle's predicted map in the RBPF-HMM) can call :func:`cast_ray_exact` / :func:`cast_ray_dda`
inside its own ``@njit`` kernel.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit, prange

from dyngrid.config import NJIT, NJIT_PARALLEL
from dyngrid.errors import InputError, OptionError

#: Two boundary crossings closer than this [cells] count as one corner crossing (diagonal step).
TIE_EPS = 1e-9

#: A jump happens when the ray code exceeds this: code − 1 is the free radius in quarter cells, so > 4 means
#: a jump of at least one cell (shorter ones cost more than an Amanatides–Woo step).
JUMP_MIN = 4

#: Ray-code unit [cells] (:data:`dyngrid.grid.distance.SKIP_QUANTUM`).
_Q = 0.25

#: Jump length [cells] of each code value ``v``: ``(v − 1)·_Q`` (a table: one load instead of a conversion
#: and two operations on the traversal's critical path; used only for ``v > JUMP_MIN``).
_JUMP_LEN = (np.arange(256, dtype=np.float64) - 1.0) * _Q

METHODS = ("exact", "dda", "march")

_INF = np.inf


# --------------------------------------------------------------------------------------------- kernels
@njit(inline="always", **NJIT)
def safe_inverse(c):
    """``1/c``, but ``±1e300`` instead of ``±inf`` for ``|c| < 1e-300`` (0 for ``c = 0``).

    A subnormal direction component (a bearing of 5e-324 rad) would make ``(b − g)·(1/c)`` = ``0·inf`` = NaN
    for a start point on a grid line, and NaN crossings never compare: the traversal would not end.
    """
    if c == 0.0:
        return 0.0
    if abs(c) < 1e-300:
        return 1e300 if c > 0.0 else -1e300
    return 1.0 / c


@njit(**NJIT)
def cast_cells_dda(occ, gx, gy, c, s, max_t):
    """Amanatides–Woo traversal in grid units.

    Parameters
    ----------
    occ : uint8 (H, W)
        1 where occupied.
    gx, gy : float
        Start point in grid units (``(x − ox)/r``) [cells].
    c, s : float
        Unit direction.
    max_t : float
        Max range [cells].

    Returns
    -------
    float
        Ray parameter [cells] of the entry point of the first occupied cell, or ``max_t`` when none is
        entered before ``max_t`` or the map border.
    """
    H, W = occ.shape
    if not (gx >= 0.0 and gx < W and gy >= 0.0 and gy < H):
        return max_t
    ix = int(math.floor(gx))
    iy = int(math.floor(gy))
    if occ[iy, ix] != 0:
        return 0.0
    stepx = 1 if c > 0.0 else (-1 if c < 0.0 else 0)
    stepy = 1 if s > 0.0 else (-1 if s < 0.0 else 0)
    invx = safe_inverse(c)
    invy = safe_inverse(s)
    # next grid lines crossed (floats holding integers); t = (b − g)/u computed afresh at every crossing
    bx = ix + (1.0 if stepx > 0 else 0.0)
    by = iy + (1.0 if stepy > 0 else 0.0)
    tx = (bx - gx) * invx if stepx != 0 else _INF
    ty = (by - gy) * invy if stepy != 0 else _INF
    while True:
        # step in x, in y, or in both when the two crossings are within TIE_EPS (a corner)
        mx = tx <= ty + TIE_EPS
        my = ty <= tx + TIE_EPS
        t = min(tx, ty)
        if mx:
            ix += stepx
            bx += stepx
            tx = (bx - gx) * invx
        if my:
            iy += stepy
            by += stepy
            ty = (by - gy) * invy
        if t >= max_t or ix < 0 or ix >= W or iy < 0 or iy >= H:
            return max_t
        if occ[iy, ix] != 0:
            return t


@njit(inline="always", **NJIT)
def _cell_entry(ix, iy, gx, gy, invx, invy, stepx, stepy):
    """Traversal state ``(bx, by, tx, ty)`` of a ray from ``(gx, gy)`` on entering cell ``(ix, iy)``: the next
    grid lines it crosses (floats holding integers) and their ray parameters, computed from those lines
    directly — so the state is the same however the ray got there (step by step, by a jump, or resumed)."""
    bx = ix + (1.0 if stepx > 0 else 0.0)
    by = iy + (1.0 if stepy > 0 else 0.0)
    tx = (bx - gx) * invx if stepx != 0 else _INF
    ty = (by - gy) * invy if stepy != 0 else _INF
    return bx, by, tx, ty


@njit(inline="always", **NJIT)
def _exact_start(stride, gx, gy, c, s):
    """Traversal state of a ray starting in the framed cell of ``(gx, gy)`` (inside the map)."""
    ix = int(gx)  # gx >= 0: truncation is floor
    iy = int(gy)
    # unsigned index: no negative-index wraparound test in the loop (the frame keeps it in range)
    idx = np.uint64((iy + 1) * stride + ix + 1)
    stepx = 1 if c > 0.0 else (-1 if c < 0.0 else 0)
    stepy = 1 if s > 0.0 else (-1 if s < 0.0 else 0)
    invx = safe_inverse(c)
    invy = safe_inverse(s)
    bx, by, tx, ty = _cell_entry(ix, iy, gx, gy, invx, invy, stepx, stepy)
    return idx, bx, by, tx, ty, invx, invy, stepx, stepy


@njit(inline="always", **NJIT)
def _exact_advance(flat, stride, W, H, gx, gy, c, s, max_t, v, t, idx, bx, by, tx, ty, invx, invy, stepx,
                   stepy):
    """One jump or one Amanatides–Woo step; returns ``(done, result, v, t, idx, bx, by, tx, ty)``."""
    if v > JUMP_MIN:
        # every occupied square is more than (v-1)/4 cells from every point of this cell
        t += (v - 1) * _Q
        if t >= max_t:
            return True, max_t, v, t, idx, bx, by, tx, ty
        px = gx + t * c
        py = gy + t * s
        if not (px >= 0.0 and px < W and py >= 0.0 and py < H):
            return True, max_t, v, t, idx, bx, by, tx, ty
        ix = int(px)
        iy = int(py)
        idx = np.uint64((iy + 1) * stride + ix + 1)
        # the next crossings come from the integer grid lines, exactly as in the plain traversal
        bx, by, tx, ty = _cell_entry(ix, iy, gx, gy, invx, invy, stepx, stepy)
        return False, 0.0, flat[idx], t, idx, bx, by, tx, ty
    # Amanatides–Woo step, branch-free: x, y, or both (corner within TIE_EPS)
    mx = tx <= ty + TIE_EPS
    my = ty <= tx + TIE_EPS
    t = min(tx, ty)
    idx = np.uint64(idx + (stepx if mx else 0) + (stepy * stride if my else 0))
    bx2 = bx + stepx
    by2 = by + stepy
    bx = bx2 if mx else bx
    by = by2 if my else by
    tx = (bx2 - gx) * invx if mx else tx
    ty = (by2 - gy) * invy if my else ty
    if t >= max_t:
        return True, max_t, v, t, idx, bx, by, tx, ty
    v = flat[idx]
    if v == 0:
        return True, t, v, t, idx, bx, by, tx, ty
    if v == 255:
        return True, max_t, v, t, idx, bx, by, tx, ty
    return False, 0.0, v, t, idx, bx, by, tx, ty


@njit(**NJIT)
def cast_cells_exact(flat, stride, gx, gy, c, s, max_t):
    """Exact sphere tracing in grid units: jumps by the free radius in free space, Amanatides–Woo near
    obstacles.

    Parameters
    ----------
    flat : uint8 ((H+2)·(W+2),)
        ``ray_code(occupied).ravel()``: the map with a one-cell frame, 0 = occupied, 255 = outside the
        map, else 1 + the free radius of :func:`dyngrid.grid.distance.skip_field` [quarter cells].
        Flattened once by the caller: a ``ravel()`` per ray costs more than the traversal.
    stride : int
        ``W + 2``, the row length of the framed grid.
    gx, gy, c, s, max_t
        As :func:`cast_cells_dda` (``gx, gy`` relative to the map's corner, not to the frame's).

    Returns
    -------
    float
        Bit-identical to :func:`cast_cells_dda` on the same occupancy.
    """
    r, _ = _cast_cells_exact_idx(flat, stride, gx, gy, c, s, max_t)
    return r


@njit(**NJIT)
def _cast_cells_exact_idx(flat, stride, gx, gy, c, s, max_t):
    """:func:`cast_cells_exact` that also returns the framed index of the cell it stopped in (``(t, idx)``;
    ``idx`` is meaningful only when ``t < max_t``)."""
    W = stride - 2
    H = flat.shape[0] // stride - 2
    if not (gx >= 0.0 and gx < W and gy >= 0.0 and gy < H):
        return max_t, np.uint64(0)
    idx, bx, by, tx, ty, invx, invy, stepx, stepy = _exact_start(stride, gx, gy, c, s)
    v = flat[idx]
    if v == 0:
        return 0.0, idx
    t = 0.0
    done = False
    r = 0.0
    while not done:
        done, r, v, t, idx, bx, by, tx, ty = _exact_advance(flat, stride, W, H, gx, gy, c, s, max_t, v, t, idx,
                                                            bx, by, tx, ty, invx, invy, stepx, stepy)
    return r, idx


@njit(inline="always", **NJIT)
def _lane_advance(flat, stride, gx, gy, c, s, v, t, idx, bx, by, tx, ty, invx, invy, stepx, stepy, ofx, ofy):
    """One jump or one Amanatides–Woo step of a ray *without a branch*: both moves are computed and the
    free radius ``v`` selects one (the choice is data-dependent, so a branch would be mispredicted about
    as often as not).  Returns ``(v, t, idx, bx, by, tx, ty)`` after the move; ``idx`` int64.

    The jump needs no bounds test: the codes of :func:`ray_code` (and the RBPF-HMM's stop-cell code) keep
    every free radius short of the map's edge, so a jump always lands inside the map.  ``ofx``/``ofy`` are
    ``1.0`` for a positive step, else ``0.0`` (the next grid line from a cell index).
    """
    jump = v > JUMP_MIN
    # jump: every occupied square is more than (v-1)/4 cells from every point of this cell
    tj = t + _JUMP_LEN[v]
    ixj = int(gx + tj * c)  # inside the map: truncation is floor
    iyj = int(gy + tj * s)
    idxj = (iyj + 1) * stride + ixj + 1
    bxj = ixj + ofx
    byj = iyj + ofy
    txj = (bxj - gx) * invx if stepx != 0 else _INF
    tyj = (byj - gy) * invy if stepy != 0 else _INF
    # Amanatides–Woo step: x, y, or both (corner within TIE_EPS); crossings from the integer grid lines
    mx = tx <= ty + TIE_EPS
    my = ty <= tx + TIE_EPS
    td = min(tx, ty)
    idxd = idx + (stepx if mx else 0) + (stepy * stride if my else 0)
    bx2 = bx + stepx
    by2 = by + stepy
    bxd = bx2 if mx else bx
    byd = by2 if my else by
    txd = (bx2 - gx) * invx if mx else tx
    tyd = (by2 - gy) * invy if my else ty
    t = tj if jump else td
    idx = idxj if jump else idxd
    bx = bxj if jump else bxd
    by = byj if jump else byd
    tx = txj if jump else txd
    ty = tyj if jump else tyd
    return flat[idx], t, idx, bx, by, tx, ty


@njit(inline="always", **NJIT)
def _lane_start(stride, gx, gy, ct, st, ca, sa):
    """Direction and traversal state of one lane (:func:`_exact_start`, ``idx`` as int64, plus the grid-line
    offsets of :func:`_lane_advance`)."""
    c, s = ray_direction(ct, st, ca, sa)
    idx, bx, by, tx, ty, invx, invy, stepx, stepy = _exact_start(stride, gx, gy, c, s)
    return (c, s, np.int64(idx), bx, by, tx, ty, invx, invy, stepx, stepy, 1.0 if stepx > 0 else 0.0,
            1.0 if stepy > 0 else 0.0)


@njit(**NJIT)
def cast_fan_exact(flat, stride, gx, gy, ct, st, cos_a, sin_a, lim_t, out_t, out_idx):
    """All beams of one pose: ``out_t[j]`` = ray parameter [cells] of beam ``j`` (as :func:`cast_cells_exact`
    with the limit ``lim_t[j]`` [cells]: the max range, or less where the caller knows that any range beyond
    it gives the same likelihood, :func:`dyngrid.sensors.robust.bz_floor_distance`), ``out_idx[j]`` the
    framed index of the cell it stopped in (when ``out_t[j] < lim_t[j]``).

    ``ct, st`` are ``cos θ, sin θ`` of the laser heading, ``cos_a, sin_a`` of the bearings.  Four
    neighbouring beams are in flight at once, each advanced by the branch-free :func:`_lane_advance` until
    it stops: one traversal alone is latency-bound (each step waits for the cell it loads) and its
    jump-or-step choice defeats the branch predictor; four independent ones fill the pipeline.  The last
    ``B mod 4`` beams go through :func:`_cast_cells_exact_idx`.  Results are bit-identical to
    :func:`cast_cells_exact` ray by ray (the same moves in the same order), hence to :func:`cast_cells_dda`.

    ``flat`` must be a code whose free radii stop short of the map's edge (:func:`ray_code`, the RBPF-HMM's
    ``free_radius_code``).
    """
    nb = cos_a.shape[0]
    W = stride - 2
    H = flat.shape[0] // stride - 2
    if not (gx >= 0.0 and gx < W and gy >= 0.0 and gy < H):
        for j in range(nb):
            out_t[j] = lim_t[j]
            out_idx[j] = 0
        return
    i_s = np.int64((int(gy) + 1) * stride + int(gx) + 1)
    v_s = flat[i_s]
    if v_s == 0:
        for j in range(nb):
            out_t[j] = 0.0
            out_idx[j] = i_s
        return
    j = 0
    while j + 4 <= nb:
        c0, s0, i0, bx0, by0, tx0, ty0, vx0, vy0, sx0, sy0, ox0, oy0 = _lane_start(stride, gx, gy, ct, st,
                                                                                  cos_a[j], sin_a[j])
        c1, s1, i1, bx1, by1, tx1, ty1, vx1, vy1, sx1, sy1, ox1, oy1 = _lane_start(stride, gx, gy, ct, st,
                                                                                  cos_a[j + 1], sin_a[j + 1])
        c2, s2, i2, bx2, by2, tx2, ty2, vx2, vy2, sx2, sy2, ox2, oy2 = _lane_start(stride, gx, gy, ct, st,
                                                                                  cos_a[j + 2], sin_a[j + 2])
        c3, s3, i3, bx3, by3, tx3, ty3, vx3, vy3, sx3, sy3, ox3, oy3 = _lane_start(stride, gx, gy, ct, st,
                                                                                  cos_a[j + 3], sin_a[j + 3])
        m0 = lim_t[j]
        m1 = lim_t[j + 1]
        m2 = lim_t[j + 2]
        m3 = lim_t[j + 3]
        v0 = v_s
        v1 = v_s
        v2 = v_s
        v3 = v_s
        t0 = 0.0
        t1 = 0.0
        t2 = 0.0
        t3 = 0.0
        # four lanes written out: their state stays in registers (lane arrays ran 3x slower, a helper that
        # also returned the liveness 3 % slower); a lane is live while below its limit in a free cell of the
        # map (0 = occupied, 255 = the frame)
        l0 = True
        l1 = True
        l2 = True
        l3 = True
        while l0 or l1 or l2 or l3:
            if l0:
                v0, t0, i0, bx0, by0, tx0, ty0 = _lane_advance(flat, stride, gx, gy, c0, s0, v0, t0, i0, bx0, by0,
                                                               tx0, ty0, vx0, vy0, sx0, sy0, ox0, oy0)
                l0 = t0 < m0 and v0 != 0 and v0 != 255
            if l1:
                v1, t1, i1, bx1, by1, tx1, ty1 = _lane_advance(flat, stride, gx, gy, c1, s1, v1, t1, i1, bx1, by1,
                                                               tx1, ty1, vx1, vy1, sx1, sy1, ox1, oy1)
                l1 = t1 < m1 and v1 != 0 and v1 != 255
            if l2:
                v2, t2, i2, bx2, by2, tx2, ty2 = _lane_advance(flat, stride, gx, gy, c2, s2, v2, t2, i2, bx2, by2,
                                                               tx2, ty2, vx2, vy2, sx2, sy2, ox2, oy2)
                l2 = t2 < m2 and v2 != 0 and v2 != 255
            if l3:
                v3, t3, i3, bx3, by3, tx3, ty3 = _lane_advance(flat, stride, gx, gy, c3, s3, v3, t3, i3, bx3, by3,
                                                               tx3, ty3, vx3, vy3, sx3, sy3, ox3, oy3)
                l3 = t3 < m3 and v3 != 0 and v3 != 255
        # a ray that stopped in an occupied cell below its limit hit it; else (limit, frame) it gives the limit
        out_t[j] = t0 if (t0 < m0 and v0 == 0) else m0
        out_t[j + 1] = t1 if (t1 < m1 and v1 == 0) else m1
        out_t[j + 2] = t2 if (t2 < m2 and v2 == 0) else m2
        out_t[j + 3] = t3 if (t3 < m3 and v3 == 0) else m3
        out_idx[j] = i0
        out_idx[j + 1] = i1
        out_idx[j + 2] = i2
        out_idx[j + 3] = i3
        j += 4
    while j < nb:
        c, s = ray_direction(ct, st, cos_a[j], sin_a[j])
        out_t[j], out_idx[j] = _cast_cells_exact_idx(flat, stride, gx, gy, c, s, lim_t[j])
        j += 1


@njit(**NJIT)
def cast_cells_march(occ, dist, gx, gy, c, s, max_t):
    """Approximate sphere tracing in grid units on a step field ``dist`` [cells].

    Steps by ``dist`` of the current cell (:attr:`RayCaster.march_step`: ``max(D − √2, 1)``) until the point
    stands in an occupied cell and returns that ray parameter; ``max_t`` when it leaves the map or passes
    ``max_t``.
    """
    H, W = occ.shape
    t = 0.0
    while True:
        px = gx + t * c
        py = gy + t * s
        if not (px >= 0.0 and px < W and py >= 0.0 and py < H):
            return max_t
        ix = int(px)
        iy = int(py)
        if occ[iy, ix] != 0:
            return t
        t += dist[iy, ix]
        if t >= max_t:
            return max_t


@njit(**NJIT)
def _to_metres(t, max_t, geom):
    if t >= max_t:
        return geom[3]
    r = t * geom[2]
    return r if r < geom[3] else geom[3]


@njit(**NJIT)
def cast_ray_exact(code, geom, x, y, c, s):
    """Expected range [m] from world point ``(x, y)`` [m] along unit direction ``(c, s)`` (exact method).

    ``code`` is :func:`ray_code` of the occupancy, ``geom`` = ``[origin_x, origin_y, resolution,
    max_range]`` (float64, [m]).  For use inside other kernels (sensor models, RBPF); see the module
    docstring for the convention.  In a loop over many rays, hoist ``code.ravel()`` and call
    :func:`cast_cells_exact` (as :func:`cast_batch_exact` does).
    """
    inv = 1.0 / geom[2]
    max_t = geom[3] * inv
    t = cast_cells_exact(code.ravel(), code.shape[1], (x - geom[0]) * inv, (y - geom[1]) * inv, c, s,
                         max_t)
    return _to_metres(t, max_t, geom)


@njit(**NJIT)
def cast_ray_dda(occ, geom, x, y, c, s):
    """Expected range [m] by plain Amanatides–Woo traversal (no distance field needed)."""
    inv = 1.0 / geom[2]
    max_t = geom[3] * inv
    t = cast_cells_dda(occ, (x - geom[0]) * inv, (y - geom[1]) * inv, c, s, max_t)
    return _to_metres(t, max_t, geom)


@njit(**NJIT)
def cast_ray_march(occ, dist, geom, x, y, c, s):
    """Expected range [m] by approximate sphere tracing on the step field ``dist`` [cells]."""
    inv = 1.0 / geom[2]
    max_t = geom[3] * inv
    t = cast_cells_march(occ, dist, (x - geom[0]) * inv, (y - geom[1]) * inv, c, s, max_t)
    return _to_metres(t, max_t, geom)


@njit(**NJIT)
def ray_direction(ct, st, ca, sa):
    """Direction ``(cos(θ+α), sin(θ+α))`` from ``cos θ, sin θ, cos α, sin α`` (no trig per ray)."""
    return ct * ca - st * sa, st * ca + ct * sa


@njit(**NJIT_PARALLEL)
def cast_batch_exact(code, geom, poses, cos_a, sin_a, out):
    """Cast all beams from all poses into ``out`` (N, B) [m] by the exact method; ``prange`` over poses.

    Four neighbouring beams are in flight at once (:func:`cast_fan_exact`): their paths are similar in
    length and share cache lines.

    Parameters
    ----------
    code : uint8 (H+2, W+2)
        :func:`ray_code` of the occupancy.
    geom : float64 (4,)
        ``[origin_x, origin_y, resolution, max_range]``.
    poses : float64 (N, 3)
        Laser poses ``(x [m], y [m], θ [rad])``.
    cos_a, sin_a : float64 (B,)
        Cosine and sine of the beam bearings in the laser frame.
    out : float64 (N, B)
    """
    n = poses.shape[0]
    nb = cos_a.shape[0]
    inv = 1.0 / geom[2]
    max_t = geom[3] * inv
    flat = code.ravel()
    stride = code.shape[1]
    lim = np.full(nb, max_t)
    for i in prange(n):
        gx = (poses[i, 0] - geom[0]) * inv
        gy = (poses[i, 1] - geom[1]) * inv
        t = np.empty(nb)
        cells = np.empty(nb, np.uint64)
        cast_fan_exact(flat, stride, gx, gy, math.cos(poses[i, 2]), math.sin(poses[i, 2]), cos_a, sin_a, lim, t,
                       cells)
        for j in range(nb):
            out[i, j] = _to_metres(t[j], max_t, geom)


@njit(**NJIT_PARALLEL)
def cast_batch_cells(occ, step, geom, poses, cos_a, sin_a, out, march):
    """As :func:`cast_batch_exact` on ``occ`` uint8 (H, W), cell by cell: the plain Amanatides–Woo traversal
    (``march`` False; ``step`` is not read), or the approximate marcher (``march`` True, ``step`` float32
    (H, W) [cells])."""
    n = poses.shape[0]
    nb = cos_a.shape[0]
    inv = 1.0 / geom[2]
    max_t = geom[3] * inv
    for i in prange(n):
        gx = (poses[i, 0] - geom[0]) * inv
        gy = (poses[i, 1] - geom[1]) * inv
        ct = math.cos(poses[i, 2])
        st = math.sin(poses[i, 2])
        for j in range(nb):
            c, s = ray_direction(ct, st, cos_a[j], sin_a[j])
            if march:
                t = cast_cells_march(occ, step, gx, gy, c, s, max_t)
            else:
                t = cast_cells_dda(occ, gx, gy, c, s, max_t)
            out[i, j] = _to_metres(t, max_t, geom)


def edge_radius(shape) -> np.ndarray:
    """Largest free radius [quarter cells] that keeps a jump inside the map, per cell: ``4k − 1`` for a cell
    ``k`` cells from the map's edge (the distance from its square to the outside is exactly ``k``), clipped
    to ``[0, 253]``.  With it no jump lands on the frame, so :func:`_lane_advance` needs no bounds test."""
    H, W = shape
    k = np.minimum.outer(np.minimum(np.arange(H), np.arange(H)[::-1]), np.minimum(np.arange(W), np.arange(W)[::-1]))
    return np.clip(4 * k.astype(np.int64) - 1, 0, 253)


# ---------------------------------------------------------------------------------------------- front
def ray_code(occupied, skip=None) -> np.ndarray:
    """The fast kernel's grid: occupancy and free radius in one uint8 array with a one-cell frame.

    Parameters
    ----------
    occupied : array_like of bool (H, W)
    skip : uint8 (H, W), optional
        :func:`dyngrid.grid.distance.skip_field` of ``occupied`` when already computed.

    Returns
    -------
    uint8 (H+2, W+2)
        ``code[iy+1, ix+1]`` is 0 for an occupied cell, else ``1 + min(skip, edge)`` (≤ 254, free radius in
        quarter cells, :func:`edge_radius`: a jump never leaves the map); the frame is 255 ("outside"), so
        the traversal needs no bounds test per step.
    """
    from dyngrid.grid.distance import skip_field

    occ = np.asarray(occupied, dtype=bool)
    if skip is None:
        skip = skip_field(occ)
    code = np.full((occ.shape[0] + 2, occ.shape[1] + 2), 255, dtype=np.uint8)
    inner = (1 + np.minimum(np.asarray(skip, dtype=np.int64), edge_radius(occ.shape))).astype(np.uint8)
    inner[occ] = 0
    code[1:-1, 1:-1] = inner
    return code


def _method_code(method: str) -> int:
    if method not in METHODS:
        raise OptionError(f"unknown ray casting method {method!r}; choose one of {', '.join(METHODS)}")
    return {"exact": 0, "dda": 1, "march": 2}[method]


def check_poses(poses, name: str = "laser_poses") -> np.ndarray:
    """``(N, 3)`` float64 C-contiguous finite poses, else :class:`InputError` naming the first bad row."""
    p = np.asarray(poses, dtype=np.float64)
    if p.ndim == 1 and p.shape == (3,):
        p = p[None, :]
    if p.ndim != 2 or p.shape[1] != 3:
        raise InputError(f"expected an (N, 3) array of poses [m, m, rad], got shape {p.shape}", field=name)
    bad = ~np.isfinite(p).all(axis=1)
    if bad.any():
        i = int(np.flatnonzero(bad)[0])
        raise InputError(f"pose {i} is not finite: {p[i].tolist()}", field=f"{name}[{i}]")
    return np.ascontiguousarray(p)


def check_angles(angles, name: str = "angles") -> np.ndarray:
    """``(B,)`` float64 finite bearings [rad], else :class:`InputError`."""
    a = np.asarray(angles, dtype=np.float64)
    if a.ndim != 1:
        raise InputError(f"expected a 1-D array of beam bearings [rad], got shape {a.shape}", field=name)
    bad = ~np.isfinite(a)
    if bad.any():
        i = int(np.flatnonzero(bad)[0])
        raise InputError(f"bearing {i} is not finite: {a[i]!r}", field=f"{name}[{i}]")
    return np.ascontiguousarray(a)


class RayCaster:
    """Expected ranges on a fixed occupancy grid, batched over poses × beams.

    Parameters
    ----------
    gridmap : dyngrid.grid.GridMap
    threshold : float
        A cell is occupied for ray casting when ``prob > threshold`` (0.6, as in Tipaldi et al. 2013).
    max_range : float
        Sensor max range [m]; rays leaving the map or reaching it return exactly ``max_range``.
    method : {"exact", "dda", "march"}
        See the module docstring; ``"exact"`` and ``"dda"`` give identical results.
    unknown_occupied : bool
        Count unknown (NaN) cells as obstacles (AMCL does); default False: unknown is passable.
    occupied : array_like of bool, optional
        Use this mask (shape of the map) instead of thresholding ``gridmap.prob``.

    Attributes
    ----------
    occ : uint8 (H, W)
        1 = occupied.
    skip : uint8 (H, W)
        Conservative free radius [quarter cells] (:func:`dyngrid.grid.distance.skip_field`).
    code : uint8 (H+2, W+2)
        :func:`ray_code`, the grid of the exact kernel.
    dist_cells : float32 (H, W)
        Centre-to-centre distance to the nearest occupied cell [cells].
    march_step : float32 (H, W)
        ``max(dist_cells − √2, 1)``, the step of the approximate marcher [cells].
    geom : float64 (4,)
        ``[origin_x, origin_y, resolution, max_range]`` for the kernels.
    """

    def __init__(self, gridmap, threshold: float = 0.6, max_range: float = 30.0, method: str = "exact",
                 unknown_occupied: bool = False, occupied=None):
        from dyngrid.grid.distance import distance_field_cells, skip_field

        self._method = _method_code(method)
        self.method = method
        if not (np.isfinite(threshold) and 0.0 <= threshold <= 1.0):
            raise OptionError(f"ray casting threshold must lie in [0, 1], got {threshold!r}")
        if not (np.isfinite(max_range) and max_range > 0.0):
            raise OptionError(f"max_range must be a positive number of metres, got {max_range!r}")
        self.gridmap = gridmap
        self.threshold = float(threshold)
        self.max_range = float(max_range)
        self.unknown_occupied = bool(unknown_occupied)
        if occupied is None:
            occupied = gridmap.occupied_mask(self.threshold, unknown_occupied=unknown_occupied)
        occupied = np.asarray(occupied, dtype=bool)
        if occupied.shape != gridmap.shape:
            raise InputError(f"occupied mask has shape {occupied.shape}, the map {gridmap.shape}",
                             gridmap.source, field="occupied")
        self.occ = np.ascontiguousarray(occupied, dtype=np.uint8)
        d = distance_field_cells(occupied)
        self.skip = skip_field(occupied)
        self.code = ray_code(occupied, self.skip)
        self.dist_cells = np.ascontiguousarray(np.minimum(d, 1e6), dtype=np.float32)
        self.march_step = np.maximum(self.dist_cells - np.float32(np.sqrt(2.0)), np.float32(1.0))
        ox, oy, _ = gridmap.origin
        self.geom = np.array([ox, oy, gridmap.resolution, self.max_range], dtype=np.float64)

    def cast(self, laser_poses, angles, out=None) -> np.ndarray:
        """Expected ranges [m] of every beam from every laser pose.

        Parameters
        ----------
        laser_poses : array_like (N, 3)
            Laser poses in the world ``(x [m], y [m], θ [rad])``.
        angles : array_like (B,)
            Beam bearings in the laser frame [rad].
        out : ndarray (N, B) float64, optional
            Written in place when given.

        Returns
        -------
        ndarray (N, B) float64
            In ``[0, max_range]``.
        """
        p = check_poses(laser_poses)
        a = check_angles(angles)
        shape = (p.shape[0], a.shape[0])
        if out is None:
            out = np.empty(shape, dtype=np.float64)
        elif out.shape != shape or out.dtype != np.float64 or not out.flags.c_contiguous:
            raise InputError(f"out must be a C-contiguous float64 array of shape {shape}", field="out")
        ca, sa = np.cos(a), np.sin(a)
        if self._method == 0:
            cast_batch_exact(self.code, self.geom, p, ca, sa, out)
        else:
            cast_batch_cells(self.occ, self.march_step, self.geom, p, ca, sa, out, self._method != 1)
        return out

    def cast_rays(self, x, y, bearing) -> np.ndarray:
        """Expected ranges [m] of single rays from world points ``x, y`` [m] at world bearings [rad]."""
        x, y, b = np.broadcast_arrays(np.asarray(x, float), np.asarray(y, float), np.asarray(bearing, float))
        poses = np.stack([x.ravel(), y.ravel(), b.ravel()], axis=1)
        return self.cast(poses, np.zeros(1))[:, 0].reshape(x.shape)

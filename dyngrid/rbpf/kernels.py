"""numba kernels of the RBPF-HMM: ray casting through each particle's predicted map, weighting, map update.

Every kernel reads the typed containers of :mod:`dyngrid.rbpf.fronts` — ``grid`` (:class:`~.fronts.Grid`),
``bel`` (:class:`~.fronts.Belief`), ``maps`` (:class:`~.fronts.Maps`), ``scan`` (:class:`~.fronts.Scan`),
``par`` (:class:`~.fronts.Params`) — which the filter builds through checked fronts.  The grid is traced in
the one-cell frame of :func:`dyngrid.grid.raycast.ray_code`, flattened row-major with stride ``W + 2``:

* ``grid.code`` uint8: 0 on cells that *may be occupied for some particle* — static occupied cells, dynamic
  cells whose shared belief or stationary occupancy exceeds the threshold, and dynamic cells some particle's
  local map holds above it — 255 on the frame, else ``1 + r`` with ``r`` a conservative free radius [quarter
  cells] (:func:`free_radius_code`).  It is rebuilt after every map update, so rays jump over all free space,
  including free dynamic cells, and stop only where a particle might see an obstacle.  The marginal weights
  trace a second code whose stop cells are the static obstacles and every dynamic cell;
* ``grid.dyn`` int32: dynamic-cell id ``k`` of each cell, −1 for static cells and the frame;
* ``maps.touched`` uint8 (D,): 1 where some particle holds an entry for the cell (else its belief is the
  shared one for every particle and no hash probe is needed).

A stop cell is *occupied for particle i* when it is static (``dyn < 0``) or its predicted belief exceeds
``occ_thresh`` (0.6 in the paper): the particle's entry ``(p_s, t_s)`` moved forward to now,
``π + (p_s − π)·exp(−(q_e + q_x)(t − t_s))`` (docs/algorithms.md §1), else the shared belief.  The traversal is
Amanatides–Woo with the jumps of :func:`dyngrid.grid.raycast.cast_cells_exact`; on a materialised
per-particle map the expected ranges are identical to the grid caster's (tested).

Ray parameters ``t`` are in cells (the ray moves one cell side per unit); a range [m] is ``t · grid.res_m``.
The scan likelihoods are chosen by name from :data:`WEIGHT_KERNELS`.
"""

from __future__ import annotations

import math
from typing import Callable, NamedTuple

import numpy as np
from numba import njit, prange

from dyngrid.config import NJIT, NJIT_PARALLEL
from dyngrid.grid.raycast import (_cell_entry, _exact_advance, _exact_start, _lane_advance, _lane_start,
                                  cast_fan_exact, safe_inverse)
from dyngrid.rbpf.localmap import PQ_SCALE, lm_compact, lm_delete, lm_put, lm_slot
from dyngrid.sensors.robust import bz_floor_distance, bz_logp

_INF = np.inf

#: Free radii are stored in quarter cells (as :func:`dyngrid.grid.distance.skip_field`).
QUANTUM = 0.25
#: Code values (1 + radius in quarter cells) above this jump; below, Amanatides–Woo steps are cheaper.
JUMP_MIN = 4
#: Stop cells one beam may record in the lock-step pass of :func:`weigh_marginal`; a beam with more is
#: traced again cell by cell (:func:`_beam_marginal_ll`).
STOPS_MAX = 48
#: Partition of [0, 1] on which :func:`weigh_joint` integrates an object's shared uniform u (midpoint rule;
#: exact where no belief lies strictly inside an interval — finer near 0 and 1, where beliefs cluster, and with
#: the default ``prior_clip`` 0.02 as an edge).
JOINT_EDGES = np.array([0.0, 0.02, 0.05, 0.1, 0.2, 0.3, 0.4, 0.5, 0.6, 0.7, 0.8, 0.9, 0.95, 0.98, 1.0])


# ------------------------------------------------------------------------------ scratch containers
class Obs(NamedTuple):
    """A particle's observations of one scan (each dynamic cell at most once): cell ids and hit flags in
    scan order, and per cell the serial of the particle-scan that last observed it and its slot."""

    cells: np.ndarray  #: int64 (D + 1,)
    hit: np.ndarray  #: uint8 (D + 1,)
    stamp: np.ndarray  #: int64 (D,)
    slot_of: np.ndarray  #: int64 (D,)


class Stops(NamedTuple):
    """The candidates of every beam of one pose (:func:`cast_fan_stops`)."""

    t: np.ndarray  #: float64 (B, STOPS_MAX): entry parameters [cells]
    idx: np.ndarray  #: int64 (B, STOPS_MAX): framed cell indexes
    n: np.ndarray  #: int64 (B,): candidates recorded; STOPS_MAX: the record is full
    no_ret: np.ndarray  #: bool (B,): the beam reached max range or the map's edge


class Beam(NamedTuple):
    """One beam of one particle for :func:`trace_beam`, in cells."""

    gx: float  #: start [cells] in grid coordinates
    gy: float
    c: float  #: direction
    s: float
    t_lim: float  #: the trace's limit [cells]
    t_end: float  #: the end point + half a cell [cells]
    t_miss: float  #: misses only before this [cells]
    end_idx: int  #: framed index of the end cell, −1 if none
    record: bool  #: record misses
    t_first: float  #: entry parameter of the first stop cell, when known (``idx_first >= 0``)
    idx_first: int  #: framed index of the first stop cell, −1 if not known


@njit(**NJIT)
def _obs_buffers(D):
    return Obs(np.empty(D + 1, np.int64), np.empty(D + 1, np.uint8), np.full(D, -1, np.int64),
               np.zeros(D, np.int64))


@njit(**NJIT)
def _stop_records(B):
    """Scratch records of :func:`cast_fan_stops` for ``B`` beams."""
    return Stops(np.empty((B, STOPS_MAX)), np.empty((B, STOPS_MAX), np.int64), np.empty(B, np.int64),
                 np.empty(B, np.bool_))


@njit(**NJIT)
def _observe(obs, nbuf, k, hit, serial):
    """Record dynamic cell ``k`` as observed (a hit wins over a miss) by particle-scan ``serial``; returns the
    new buffer length."""
    if obs.stamp[k] != serial:
        obs.stamp[k] = serial
        obs.slot_of[k] = nbuf
        obs.cells[nbuf] = k
        obs.hit[nbuf] = hit
        return nbuf + 1
    if hit:
        obs.hit[obs.slot_of[k]] = 1
    return nbuf


# ------------------------------------------------------------------------------------------ the grid
@njit(**NJIT_PARALLEL)
def squared_distance(mask, g, out):
    """Exact squared Euclidean distance [cells²] from each cell centre to the nearest ``mask`` cell centre
    (Felzenszwalb & Huttenlocher 2012, "Distance transforms of sampled functions", two 1-D passes, each
    parallel over its independent columns / rows); ``g`` int64 (H, W) scratch, ``out`` float64 (H, W); 1e12
    where there is no mask cell."""
    H, W = mask.shape
    inf = 1 << 40
    for x in prange(W):  # pass 1: distance along each column
        d = inf
        for y in range(H):
            d = 0 if mask[y, x] else (d + 1 if d < inf else inf)
            g[y, x] = d
        d = inf
        for y in range(H - 1, -1, -1):
            d = 0 if mask[y, x] else (d + 1 if d < inf else inf)
            if d < g[y, x]:
                g[y, x] = d
    for y in prange(H):  # pass 2: lower envelope of the parabolas (x - q)² + g(q)² along each row
        v = np.empty(W, np.int64)
        z = np.empty(W + 1, np.float64)
        k = -1
        for q in range(W):
            gq = g[y, q]
            if gq >= inf:
                continue
            fq = float(gq * gq)
            while k >= 0:
                p = v[k]
                fp = float(g[y, p] * g[y, p])
                sx = ((fq + q * q) - (fp + p * p)) / (2.0 * (q - p))
                if sx <= z[k]:
                    k -= 1
                else:
                    break
            k += 1
            v[k] = q
            z[k] = -1e300 if k == 0 else ((fq + q * q) - (float(g[y, v[k - 1]] ** 2) + v[k - 1] * v[k - 1])) / (
                2.0 * (q - v[k - 1]))
            z[k + 1] = 1e300
        if k < 0:
            for x in range(W):
                out[y, x] = 1e12
            continue
        j = 0
        for x in range(W):
            while z[j + 1] < x:
                j += 1
            p = v[j]
            out[y, x] = (x - p) * (x - p) + float(g[y, p] * g[y, p])


@njit(**NJIT_PARALLEL)
def free_radius_code(mask, g, d2, code):
    """Fill ``code`` (H+2, W+2): 0 on ``mask``, 255 on the frame, else ``1 + min(⌊4(D − √2)⌋, 4k − 1, 253)``
    with ``k`` the cell's distance to the map's edge [cells].

    ``D`` is the exact Euclidean distance between cell centres to the nearest mask cell: every point of the
    cell is farther than ``D − √2`` from every point of a mask cell, so a jump of that length [cells] never
    enters one.  Radii are stored in quarter cells, so jumps near obstacles are not rounded down to whole
    cells (as the grid caster's :func:`dyngrid.grid.distance.skip_field`).
    """
    squared_distance(mask, g, d2)
    H, W = mask.shape
    code[:, :] = 255
    s2 = math.sqrt(2.0)
    for y in prange(H):
        for x in range(W):
            if mask[y, x]:
                code[y + 1, x + 1] = 0
            else:
                r = int(math.floor((math.sqrt(d2[y, x]) - s2) / QUANTUM - 1e-6))
                # and short of the map's edge (dyngrid.grid.raycast.edge_radius): jumps land inside the map
                k = min(min(x, W - 1 - x), min(y, H - 1 - y))
                if r > 4 * k - 1:
                    r = 4 * k - 1
                if r < 0:
                    r = 0
                elif r > 253:
                    r = 253
                code[y + 1, x + 1] = 1 + r


@njit(**NJIT_PARALLEL)
def maybe_occupied(bel, maps, static_occ, cell_index, occ_thresh, mask):
    """``mask`` (H, W) bool = static occupied ∪ dynamic cells (flat index ``cell_index``) possibly occupied
    for some particle; ``maps.touched`` (D,) = 1 where some particle holds an entry.  Parallel over
    particles: threads may set the same flag at once, always to the same value (1)."""
    pi, shared = bel.pi, bel.shared
    keys, pq, touched = maps.keys, maps.pq, maps.touched
    D = cell_index.size
    mask[:, :] = static_occ
    touched[:] = 0
    flat = mask.ravel()
    occ_q = occ_thresh * PQ_SCALE
    hot = np.zeros(D, np.uint8)
    for k in prange(D):
        if shared[k] > occ_thresh or pi[k] > occ_thresh:
            hot[k] = 1
    for i in prange(keys.shape[0]):
        for s in range(keys.shape[1]):
            k = keys[i, s]
            # write only a flag not yet set: particles share cells, and two threads writing the same cache
            # line over and over would stall each other
            if k >= 0:
                if touched[k] == 0:
                    touched[k] = 1
                if hot[k] == 0 and pq[i, s] > occ_q:
                    hot[k] = 1
    for k in prange(D):
        if hot[k]:
            flat[cell_index[k]] = True


# ------------------------------------------------------------------------------------------ beliefs
@njit(**NJIT)
def _predict(p, pi, x):
    """Belief ``p`` moved forward by ``x = (q_e + q_x)·Δt``: ``π + (p − π)·exp(−x)`` (docs/algorithms.md §1), with
    exp(−x) to 2nd order when x is small (rates of 1/hours over a session): error below x³/6 < 2e-10."""
    lam = 1.0 - x + 0.5 * x * x if x < 1e-3 else math.exp(-x)
    return pi + (p - pi) * lam


@njit(**NJIT)
def _entry_belief(maps, bel, i, s, k):
    """Particle ``i``'s entry in slot ``s`` (cell ``k``) moved forward to ``bel.now_s``."""
    return _predict(maps.pq[i, s] / PQ_SCALE, bel.pi[k], bel.rate[k] * (bel.now_s - bel.times_s[maps.tq[i, s]]))


@njit(**NJIT)
def cell_belief(maps, bel, i, k):
    """Predicted P(occupied) of dynamic cell ``k`` for particle ``i`` at ``bel.now_s``."""
    s = lm_slot(maps.keys, i, k)
    if s < 0:
        return bel.shared[k]
    return _entry_belief(maps, bel, i, s, k)


@njit(**NJIT)
def _belief(maps, bel, i, k):
    """:func:`cell_belief`, without the hash probe where no particle holds the cell."""
    if maps.touched[k] == 0:
        return bel.shared[k]
    return cell_belief(maps, bel, i, k)


@njit(**NJIT)
def mean_belief(maps, bel, w, acc, held):
    """Weighted mean predicted belief of every dynamic cell over the particles (``w`` sums to 1):
    ``acc[k] = shared[k] + Σ_i w_i (p_ik − shared[k])`` over the particles i that hold k; ``held[k]`` = some
    particle holds k."""
    keys, shared = maps.keys, bel.shared
    acc[:] = shared
    held[:] = False
    for i in range(keys.shape[0]):
        wi = w[i]
        for s in range(keys.shape[1]):
            k = keys[i, s]
            if k >= 0:
                acc[k] += wi * (_entry_belief(maps, bel, i, s, k) - shared[k])
                held[k] = True


# ------------------------------------------------------------------------------------------ tracing
@njit(**NJIT)
def trace_beam(grid, bel, maps, par, i, beam, obs, nbuf, serial):
    """Trace one beam of particle ``i``.

    Returns the ray parameter [cells] of the first cell occupied for the particle (``beam.t_lim`` if none).
    With ``beam.record``, the first ``par.max_misses`` dynamic cells *occupied for the particle* that the beam
    crosses more than the margin before the end point (``t < beam.t_miss``) — obstacles it expected where the
    beam went through, beyond what pose and range errors explain — are appended to the particle's
    observations ``obs`` as misses (particle-scan ``serial``, each cell once), and the trace goes on up to
    ``beam.t_end`` or until they are found; it never passes a static obstacle.  Returns ``(t_hit, nbuf,
    t_static)``, ``t_static`` the parameter of the static obstacle that ended the trace (``t_lim`` if none).

    ``beam.idx_first >= 0``: the ray's first stop cell (framed index) and its entry parameter ``t_first``, as
    :func:`dyngrid.grid.raycast.cast_fan_exact` found them — the trace resumes there instead of walking the
    free cells before it again.  The traversal state on entering a cell follows from the cell alone (the
    crossings come from its integer grid lines), so the result is the same as tracing from the start.
    """
    code, dyn, stride, H, W = grid.code, grid.dyn, grid.stride, grid.H, grid.W
    gx, gy, c, s = beam.gx, beam.gy, beam.c, beam.s
    max_t, t_miss, record = beam.t_lim, beam.t_miss, beam.record
    max_misses, occ_thresh = par.max_misses, par.occ_thresh
    t_hit = max_t
    found = False
    misses = 0
    if not (gx >= 0.0 and gx < W and gy >= 0.0 and gy < H):
        return t_hit, nbuf, max_t
    # the grid caster's traversal state and step (jumps in quarter cells, branch-free Amanatides-Woo)
    idx, bx, by, tx, ty, invx, invy, stepx, stepy = _exact_start(stride, gx, gy, c, s)
    t = 0.0
    idx_first = beam.idx_first
    if idx_first >= 0:  # resume at the first stop cell: the state on entering it, from its grid lines
        idx = np.uint64(idx_first)
        t = beam.t_first
        bx, by, tx, ty = _cell_entry(idx_first % stride - 1, idx_first // stride - 1, gx, gy, invx, invy, stepx,
                                     stepy)
    v = code[idx]
    while True:
        if v == 0:
            k = dyn[idx]
            if k < 0:  # static obstacle: the beam ends here for this particle
                if not found:
                    t_hit = t
                return t_hit, nbuf, t
            occ = _belief(maps, bel, i, k) > occ_thresh
            if occ and not found:
                t_hit = t
                found = True
            if occ and record and misses < max_misses and np.int64(idx) != beam.end_idx and t < t_miss:
                # the particle expected an obstacle here, the beam went through: a miss
                misses += 1
                nbuf = _observe(obs, nbuf, k, 0, serial)
        if found and (not record or t >= t_miss or misses >= max_misses):
            return t_hit, nbuf, max_t
        done, r, v, t, idx, bx, by, tx, ty = _exact_advance(code, stride, W, H, gx, gy, c, s, max_t, v, t, idx,
                                                            bx, by, tx, ty, invx, invy, stepx, stepy)
        if done and r >= max_t:  # max range, or out of the map
            return t_hit, nbuf, max_t
        # done with r < max_t: a stop cell (v == 0), decided at the top of the loop


@njit(**NJIT)
def _apply_observations(maps, bel, par, i, obs, nbuf, scratch):
    """HMM correction (Bayes, P(hit|o) = h_o, P(hit|f) = h_f) of the particle's observed cells; a result
    within ``store_eps`` of the shared belief is not stored.  Rows over 3/4 full are compacted first
    (``scratch``: the row buffers of :func:`~dyngrid.rbpf.localmap.lm_compact`)."""
    keys, pq, tq = maps.keys, maps.pq, maps.tq
    h_o, h_f, step = par.h_o, par.h_f, bel.step
    C = keys.shape[1]
    limit = (3 * C) // 4
    used = 0
    for sl in range(C):
        if keys[i, sl] != -1:
            used += 1
    for j in range(nbuf):
        k = obs.cells[j]
        p = cell_belief(maps, bel, i, k)
        if obs.hit[j]:
            p = p * h_o / (p * h_o + (1.0 - p) * h_f)
        else:
            p = p * (1.0 - h_o) / (p * (1.0 - h_o) + (1.0 - p) * (1.0 - h_f))
        if abs(p - bel.shared[k]) <= par.store_eps:
            lm_delete(keys, i, k)
            continue
        if used >= limit:
            used = lm_compact(keys, pq, tq, i, step, bel.times_s, bel.horizon_s, limit // 2, scratch)
        if lm_slot(keys, i, k) < 0:
            used += 1
        lm_put(keys, pq, tq, i, k, p, step)


class StepPlan(NamedTuple):
    """Per scan, the beams :func:`rbpf_step` traces: which weigh (``w_b``) and which record misses
    (``rec_b``), each trace's limit [cells], and the traced beams ``fb`` with their directions and limits."""

    lim_b: np.ndarray
    rec_b: np.ndarray
    w_b: np.ndarray
    fb: np.ndarray
    f_cos: np.ndarray
    f_sin: np.ndarray
    f_lim: np.ndarray


@njit(**NJIT)
def _step_plan(grid, scan, par, weigh, update):
    """The :class:`StepPlan` of one scan."""
    ranges, upd_beam = scan.ranges_m, scan.upd_beam
    inv, max_t, zmax = grid.cells_per_m, grid.max_range_cells, grid.max_range_m
    B = ranges.size
    # an expected range beyond z + this [cells] weighs exactly the BZ floor: the weighing trace stops there
    cut_t = bz_floor_distance(par.inv_sigma2, par.c_bz) * inv
    lim_b = np.full(B, max_t)
    rec_b = np.zeros(B, np.bool_)
    w_b = np.zeros(B, np.bool_)  # beams that enter the weight
    fb = np.empty(B, np.int64)
    nf = 0
    for b in range(B):
        z = ranges[b]
        rec_b[b] = update and upd_beam[b] and (z < zmax or par.max_range_misses)
        w_b[b] = weigh and not (par.skip_max_range and z >= zmax)
        if w_b[b]:
            lim_b[b] = min(max_t, z * inv + cut_t)
        if w_b[b] or rec_b[b]:
            fb[nf] = b
            nf += 1
    fb = fb[:nf]
    return StepPlan(lim_b, rec_b, w_b, fb, scan.cos_a[fb], scan.sin_a[fb], lim_b[fb])


@njit(**NJIT_PARALLEL)
def rbpf_step(grid, bel, maps, scan, par, weigh, update, sel, out_ll, counts):
    """Weight and/or map update of the particles ``sel`` (int64 indexes; all of them, or those that survive
    resampling) in one traversal per beam.

    ``weigh``: ``out_ll[i] = Σ_b log BZ(z_b − ẑ_b)`` under the particle's predicted map
    (:func:`dyngrid.sensors.robust.bz_logp`, ``c_bz = d_c²/σ²``; a max-range reading is compared with the
    expected range truncated at max range, or with ``par.skip_max_range`` left out of the weight — it still
    updates the map); a trace stops at ``z_b +`` :func:`~dyngrid.sensors.robust.bz_floor_distance`, beyond
    which every ẑ gives the same (floor) term.  ``update``: for the beams with ``scan.upd_beam[b]``, the first
    ``par.max_misses`` cells the particle believed occupied on the way, more than ``par.miss_margin_cells``
    before the end point, get a miss and the end cell — the cell half a cell beyond the measured end point,
    which lies on the obstacle's surface — a hit; a max-range reading gives misses only (docs/algorithms.md
    §1), along its whole length, when ``par.max_range_misses`` (else it updates nothing); each observed cell
    once per scan, a hit winning; then the HMM correction (:func:`_apply_observations`).  The weight is
    computed from the map *before* this scan's update.  ``counts[i]``: live entries after.

    Every traced beam is first cast in lock step, four at a time, on the stop cells of all particles
    (:func:`~dyngrid.grid.raycast.cast_fan_exact`); only where the first stop cell leaves the outcome open (a
    dynamic cell free for the particle, or one occupied for it where a map-update beam would record a miss)
    is it traced cell by cell (:func:`trace_beam`, resumed at that cell).
    """
    code, dyn, stride, H, W = grid.code, grid.dyn, grid.stride, grid.H, grid.W
    inv, max_t, res, zmax = grid.cells_per_m, grid.max_range_cells, grid.res_m, grid.max_range_m
    poses, cos_a, sin_a, ranges = scan.poses, scan.cos_a, scan.sin_a, scan.ranges_m
    keys = maps.keys
    inv_sigma2, c_bz, occ_thresh, miss_margin_cells = par.inv_sigma2, par.c_bz, par.occ_thresh, par.miss_margin_cells
    plan = _step_plan(grid, scan, par, weigh, update)
    lim_b, rec_b, w_b = plan.lim_b, plan.rec_b, plan.w_b
    f_cos, f_sin, f_lim = plan.f_cos, plan.f_sin, plan.f_lim
    nf = plan.fb.size
    N = poses.shape[0]
    D = bel.pi.size
    C = keys.shape[1]
    B = cos_a.size
    M = sel.size
    n_chunks = par.n_chunks
    for ch in prange(n_chunks):
        lo = (M * ch) // n_chunks
        hi = (M * (ch + 1)) // n_chunks
        obs = _obs_buffers(D)  # each dynamic cell at most once per particle and scan
        scratch = (np.empty(C, np.int32), np.empty(C, np.uint16), np.empty(C, np.uint16))
        t_u = np.empty(nf)
        cell_u = np.empty(nf, np.uint64)
        for ii in range(lo, hi):
            i = sel[ii]
            serial = i + N * bel.step
            ct = math.cos(poses[i, 2])
            stn = math.sin(poses[i, 2])
            gx = (poses[i, 0] - grid.origin_x_m) * inv
            gy = (poses[i, 1] - grid.origin_y_m) * inv
            acc = 0.0
            acc_nr = 0.0  # the floored no-return readings (par.floor_max_range), summed apart
            nbuf = 0
            if nf > 0:
                cast_fan_exact(code, stride, gx, gy, ct, stn, f_cos, f_sin, f_lim, t_u, cell_u)
            jf = 0
            for b in range(B):
                rec = rec_b[b]
                wgt = w_b[b]
                if not wgt and not rec:
                    continue
                c = ct * cos_a[b] - stn * sin_a[b]
                s = stn * cos_a[b] + ct * sin_a[b]
                z = ranges[b]
                # the trace's limit (lim): max range, or where the weight no longer changes (beyond t_end)
                lim = lim_b[b]
                t_end = max_t
                t_miss = max_t
                end_idx = -1
                end_k = -1
                if rec:
                    # a no-return reading crossed every cell up to max range: misses only
                    hit = z < zmax
                    t_end = z * inv + 0.5 if hit else max_t
                    t_miss = z * inv - miss_margin_cells if hit else max_t
                    if hit:
                        ex = gx + t_end * c
                        ey = gy + t_end * s
                        if ex >= 0.0 and ex < W and ey >= 0.0 and ey < H:
                            end_idx = (int(ey) + 1) * stride + int(ex) + 1
                            end_k = dyn[end_idx]
                # the lock-step cast decides unless its stop cell leaves the outcome open (as trace_beam)
                t = t_u[jf]
                t_static = lim
                exact = True
                if t < lim:
                    k = dyn[cell_u[jf]]
                    if k < 0:  # static obstacle: the ray ends here, nothing before it can be occupied
                        t_static = t
                    elif not (_belief(maps, bel, i, k) > occ_thresh):
                        exact = False  # free for this particle: the ray goes on
                    elif rec and t < t_miss:
                        exact = False  # occupied, well before the end point: misses to record
                jf += 1
                if not exact:  # resumed at the stop cell (nothing before it can be occupied or missed)
                    beam = Beam(gx, gy, c, s, lim, t_end, t_miss, end_idx, rec, t, np.int64(cell_u[jf - 1]))
                    t, nbuf, t_static = trace_beam(grid, bel, maps, par, i, beam, obs, nbuf, serial)
                if wgt:
                    zhat = zmax if t >= max_t else min(t * res, zmax)
                    if par.floor_max_range and z >= zmax:
                        acc_nr += bz_logp(z - zhat, inv_sigma2, par.nr_c_bz)
                    else:
                        acc += bz_logp(z - zhat, inv_sigma2, c_bz)
                if end_k >= 0 and t_static > t_end - 1.0:
                    # the end cell is observed unless a static obstacle blocks the particle's ray before it
                    # (a trace that stopped early, after its misses, is taken as unblocked)
                    nbuf = _observe(obs, nbuf, end_k, 1, serial)
            if update and nbuf > 0:
                _apply_observations(maps, bel, par, i, obs, nbuf, scratch)
            if weigh:
                out_ll[i] = acc + acc_nr
            if update:
                n = 0
                for sl in range(C):
                    if keys[i, sl] >= 0:
                        n += 1
                counts[i] = n


@njit(**NJIT)
def weigh_bz(grid, bel, maps, scan, par, out):
    """The paper's weight: ``out[i] = Σ_b log BZ(z_b − ẑ_b)`` with ẑ ray cast in particle i's thresholded
    predicted map (:func:`rbpf_step` without the map update)."""
    rbpf_step(grid, bel, maps, scan, par, True, False, np.arange(scan.poses.shape[0]), out, np.empty(0, np.int64))


@njit(**NJIT_PARALLEL)
def expected_ranges(grid, bel, maps, scan, par, out):
    """Expected range [m] of every beam of every particle under its predicted map, into ``out`` (N, B)."""
    inv, max_t, res, zmax = grid.cells_per_m, grid.max_range_cells, grid.res_m, grid.max_range_m
    poses, cos_a, sin_a = scan.poses, scan.cos_a, scan.sin_a
    for i in prange(poses.shape[0]):
        obs = _obs_buffers(0)  # no misses are recorded (a container made before the loop cannot enter it)
        ct = math.cos(poses[i, 2])
        st = math.sin(poses[i, 2])
        gx = (poses[i, 0] - grid.origin_x_m) * inv
        gy = (poses[i, 1] - grid.origin_y_m) * inv
        for b in range(cos_a.size):
            c = ct * cos_a[b] - st * sin_a[b]
            s = st * cos_a[b] + ct * sin_a[b]
            t, _, _ = trace_beam(grid, bel, maps, par, i, Beam(gx, gy, c, s, max_t, max_t, max_t, -1, False, 0.0, -1),
                                 obs, 0, -2)
            out[i, b] = zmax if t >= max_t else min(t * res, zmax)


# ------------------------------------------------------------------------------ the exact likelihood
@njit(**NJIT)
def _beam_exact_ll(grid, bel, maps, par, i, ray, t_end, hit):
    """Σ log P(miss) over the cells before the end point + log P(hit) at it, relative to a perfect fit
    (P(miss | free) = 1 − h_f per crossed cell, h_o at the end); ``ray = (gx, gy, c, s)`` [cells], ``t_end``
    the end point [cells].

    To tolerate range noise and the discretisation, the hit is scored with the most occupied cell within
    one cell of the end point along the beam, and those cells are not scored as misses.
    """
    dyn, prior, stride, H, W = grid.dyn, grid.prior, grid.stride, grid.H, grid.W
    h_o, h_f = par.h_o, par.h_f
    gx, gy, c, s = ray
    ll = 0.0
    ix = int(math.floor(gx))
    iy = int(math.floor(gy))
    stepx = 1 if c > 0.0 else (-1 if c < 0.0 else 0)
    stepy = 1 if s > 0.0 else (-1 if s < 0.0 else 0)
    invx = safe_inverse(c) if stepx != 0 else 0.0
    invy = safe_inverse(s) if stepy != 0 else 0.0
    bx = ix + (1.0 if stepx > 0 else 0.0)
    by = iy + (1.0 if stepy > 0 else 0.0)
    tx = (bx - gx) * invx if stepx != 0 else _INF
    ty = (by - gy) * invy if stepy != 0 else _INF
    lm_f = math.log(1.0 - h_f)
    t = 0.0
    p_end = -1.0
    while True:
        t_next = tx if tx < ty else ty
        if ix < 0 or ix >= W or iy < 0 or iy >= H:
            break
        idx = (iy + 1) * stride + ix + 1
        k = dyn[idx]
        if k >= 0:
            p = _belief(maps, bel, i, k)
        else:
            p = prior[iy, ix]
        if hit and t_next >= t_end - 1.0:
            if t > t_end + 1.0:
                break
            if p > p_end:
                p_end = p
        else:
            if not hit and t >= t_end:
                break
            ll += math.log(p * (1.0 - h_o) + (1.0 - p) * (1.0 - h_f)) - lm_f
        if tx < ty:
            t = tx
            ix += stepx
            bx += stepx
            tx = (bx - gx) * invx
        else:
            t = ty
            iy += stepy
            by += stepy
            ty = (by - gy) * invy
    if hit:
        if p_end < 0.0:
            p_end = 0.0
        ll += math.log(p_end * h_o + (1.0 - p_end) * h_f) - math.log(h_o)
    return ll


@njit(**NJIT_PARALLEL)
def weigh_exact(grid, bel, maps, scan, par, out):
    """Marginal log-likelihood of the scan under each particle's map belief, hit/miss model
    (docs/algorithms.md §3).

    Per beam (:func:`_beam_exact_ll`): Σ over traversed cells of log P(miss | belief) and log P(hit | belief)
    at the end point (none for a max-range reading), relative to a perfectly explained beam, then floored
    like Blake–Zisserman: ``log(exp(ll) + ε)``, so one unexplained beam costs at most ``−log ε``.
    """
    inv, zmax, log_eps = grid.cells_per_m, grid.max_range_m, par.log_eps
    poses, cos_a, sin_a, ranges = scan.poses, scan.cos_a, scan.sin_a, scan.ranges_m
    for i in prange(poses.shape[0]):
        ct = math.cos(poses[i, 2])
        st = math.sin(poses[i, 2])
        gx = (poses[i, 0] - grid.origin_x_m) * inv
        gy = (poses[i, 1] - grid.origin_y_m) * inv
        acc = 0.0
        acc_nr = 0.0  # the floored no-return readings (par.floor_max_range), summed apart
        for b in range(cos_a.size):
            c = ct * cos_a[b] - st * sin_a[b]
            s = st * cos_a[b] + ct * sin_a[b]
            hit = ranges[b] < zmax
            t_end = ranges[b] * inv
            ll = _beam_exact_ll(grid, bel, maps, par, i, (gx, gy, c, s), t_end, hit)
            nr = par.floor_max_range and not hit
            le = par.nr_log_eps if nr else log_eps
            m = ll if ll > le else le
            term = m + math.log1p(math.exp(-abs(ll - le)))
            if nr:
                acc_nr += term
            else:
                acc += term
        out[i] = acc + acc_nr


# ------------------------------------------------------------------ the marginal (forward-model) likelihood
@njit(inline="always", **NJIT)
def _first_return(lik, mass, mass_run, q_run, t_prev, t, q, g, objects):
    """One dynamic candidate at ray parameter ``t`` [cells] with belief ``q`` and BZ kernel ``g`` in the
    first-return sum of :func:`_beam_marginal_ll`: with ``objects``, a gap over 1.5 cells since the previous
    candidate (``t_prev``) starts a new object, and the return comes here with ``mass_run·(q − q_run)⁺``;
    else the cell is an independent coin.  Returns ``(lik, mass, mass_run, q_run, t_prev)``."""
    if objects:
        if t - t_prev > 1.5:  # a gap: a new object
            mass_run = mass
            q_run = 0.0
        t_prev = t
        if q > q_run:
            lik += mass_run * (q - q_run) * g
            q_run = q
            mass = mass_run * (1.0 - q_run)
    else:
        lik += mass * q * g
        mass *= 1.0 - q
    return lik, mass, mass_run, q_run, t_prev


@njit(**NJIT)
def _beam_marginal_ll(grid, bel, maps, par, i, ray, z, cut_t, eps, objects):
    """``log(Σ_k w_k·exp(−(z − r_k)²/σ²) + ε)`` for one beam ``ray = (gx, gy, c, s)`` [cells] of particle
    ``i`` with reading ``z`` [m]: Blake–Zisserman marginalised over the map.

    Along the beam, the cells that may be occupied (``code == 0``: static obstacles and every dynamic cell)
    are the candidates k for the first return, at the range r_k where the beam enters them; with q_k the
    particle's predicted belief (1 for a static obstacle), the first return is at k with probability
    w_k = q_k·Π_{j<k}(1 − q_j), and the beam returns nothing (expected range = max range) with the rest
    (the forward sensor model of Thrun, "Learning occupancy grid maps with forward sensor models", 2003,
    with the BZ residual of docs/algorithms.md §4).  Σ w_k = 1, so ε is the same floor as in
    :func:`dyngrid.sensors.robust.bz_logp`, and on a map of beliefs 0 / 1 the two are equal (``eps`` is ε:
    ``par.eps``, or :func:`_beam_floor`'s for a no-return reading).  Candidates beyond ``cut_t`` [cells]
    (z + 1.5·d_c) add less than ε^2.25 each and are not visited.

    ``objects``: a run of dynamic cells the beam crosses one after the other (no gap over 1.5 cells) is one
    object — a parked car is there or not, its cells are not independent coins — so the run's cells are
    coupled comonotonically (cell j occupied when its belief exceeds a uniform u shared by the run): the return
    comes at the run's j-th cell with probability ``mass·(q_j − max_{l<j} q_l)⁺`` and the beam leaves the run
    with ``mass·(1 − max q)``.  Independent cells (``objects`` False) let a car believed present with 0.3
    block the beam with 1 − 0.7ⁿ over its n cells — nearly surely for a car's 20–45 cells — where the object
    model gives 0.3.  On beliefs 0 / 1, and on runs of one cell, the two are equal.
    """
    code, dyn, stride, H, W = grid.code, grid.dyn, grid.stride, grid.H, grid.W
    max_t, res = grid.max_range_cells, grid.res_m
    inv_sigma2 = par.inv_sigma2
    gx, gy, c, s = ray
    mass = 1.0
    lik = 0.0
    zmax = max_t * res
    if not (gx >= 0.0 and gx < W and gy >= 0.0 and gy < H):
        d = z - zmax
        return math.log(math.exp(-d * d * inv_sigma2) + eps)
    idx, bx, by, tx, ty, invx, invy, stepx, stepy = _exact_start(stride, gx, gy, c, s)
    v = code[idx]
    t = 0.0
    t_prev = -2.0  # entry parameter of the previous dynamic cell [cells]
    mass_run = 1.0  # mass on entering the current run of dynamic cells
    q_run = 0.0  # largest belief of the run so far
    while True:
        if v == 0:
            k = dyn[idx]
            d = z - t * res
            g = math.exp(-d * d * inv_sigma2)
            if k < 0:  # static obstacle: the beam ends here
                lik += mass * g
                mass = 0.0
                break
            q = _belief(maps, bel, i, k)
            lik, mass, mass_run, q_run, t_prev = _first_return(lik, mass, mass_run, q_run, t_prev, t, q, g, objects)
            if mass < 1e-12:
                break
        if t > cut_t:
            break
        done, r, v, t, idx, bx, by, tx, ty = _exact_advance(code, stride, W, H, gx, gy, c, s, max_t, v, t, idx,
                                                            bx, by, tx, ty, invx, invy, stepx, stepy)
        if done and r >= max_t:  # nothing more on the way: no return
            d = z - zmax
            lik += mass * math.exp(-d * d * inv_sigma2)
            break
    return math.log(lik + eps)


@njit(inline="always", **NJIT)
def _stop_test(dyn, v, t, idx, cut, max_t, j, n, rec_t, rec_i):
    """The candidate test of :func:`_beam_marginal_ll` at one position of lane ``j``, for the start cell
    (:func:`cast_fan_stops` writes it out in its lanes, which keeps the four traversals in registers).  The
    position is written to the record's next slot, which a stop cell (``v == 0``) keeps.  The lane ends at max range or
    the map's edge (the beam returns nothing; the position is no candidate), at a static obstacle, beyond
    ``cut`` [cells], or when the record is full.  Returns ``(n, live)``."""
    rec_t[j, n] = t
    rec_i[j, n] = idx
    n += t < max_t and v == 0
    live = t < max_t and v != 255 and t <= cut and n < STOPS_MAX and not (v == 0 and dyn[idx] < 0)
    return n, live


@njit(**NJIT)
def cast_fan_stops(grid, gx, gy, ct, st, cos_a, sin_a, cut_t, stops):
    """Every candidate of :func:`_beam_marginal_ll` of all beams of one pose (``(gx, gy)`` [cells], heading
    ``(ct, st)``), four beams in lock step.

    Each beam moves as :func:`dyngrid.grid.raycast.cast_fan_exact` moves it (the same jumps and steps,
    :func:`~dyngrid.grid.raycast._lane_advance`), but goes on through dynamic stop cells, recording each one
    it enters — ``stops.t[j, :stops.n[j]]`` [cells], ``stops.idx[j, :stops.n[j]]`` (framed cell index; the
    last is a static obstacle when it ended the beam) — until a static obstacle, the first position beyond
    ``cut_t[j]`` [cells], or max range / the map's edge (``stops.no_ret[j]``: the beam returns nothing there).
    These are exactly the positions at which the cell-by-cell trace tests for a candidate, so
    :func:`_marginal_from_stops` gives its result bit for bit; ``stops.n[j] == STOPS_MAX`` means the record is
    full and the beam must be traced again.  The belief lookups are left to the second pass, so the four
    traversals stay in registers.  Needs a code whose free radii stop short of the map's edge
    (:func:`free_radius_code`) and a pose inside the map."""
    code, dyn, stride, max_t = grid.code, grid.dyn, grid.stride, grid.max_range_cells
    rec_t, rec_i, n_rec, no_ret = stops.t, stops.idx, stops.n, stops.no_ret
    nb = cos_a.shape[0]
    i_s = np.int64((int(gy) + 1) * stride + int(gx) + 1)
    v_s = code[i_s]
    j = 0
    while j < nb:
        lanes = min(4, nb - j)
        # pad lanes (beyond the last beam) repeat it and are never live
        j1 = min(j + 1, nb - 1)
        j2 = min(j + 2, nb - 1)
        j3 = min(j + 3, nb - 1)
        c0, s0, i0, bx0, by0, tx0, ty0, vx0, vy0, sx0, sy0, ox0, oy0 = _lane_start(stride, gx, gy, ct, st,
                                                                                  cos_a[j], sin_a[j])
        c1, s1, i1, bx1, by1, tx1, ty1, vx1, vy1, sx1, sy1, ox1, oy1 = _lane_start(stride, gx, gy, ct, st,
                                                                                  cos_a[j1], sin_a[j1])
        c2, s2, i2, bx2, by2, tx2, ty2, vx2, vy2, sx2, sy2, ox2, oy2 = _lane_start(stride, gx, gy, ct, st,
                                                                                  cos_a[j2], sin_a[j2])
        c3, s3, i3, bx3, by3, tx3, ty3, vx3, vy3, sx3, sy3, ox3, oy3 = _lane_start(stride, gx, gy, ct, st,
                                                                                  cos_a[j3], sin_a[j3])
        m0 = cut_t[j]
        m1 = cut_t[j1]
        m2 = cut_t[j2]
        m3 = cut_t[j3]
        v0 = v_s
        v1 = v_s
        v2 = v_s
        v3 = v_s
        t0 = 0.0
        t1 = 0.0
        t2 = 0.0
        t3 = 0.0
        # the start cell is every beam's first position
        n0, l0 = _stop_test(dyn, v0, t0, i0, m0, max_t, j, 0, rec_t, rec_i)
        n1, l1 = _stop_test(dyn, v1, t1, i1, m1, max_t, j1, 0, rec_t, rec_i)
        n2, l2 = _stop_test(dyn, v2, t2, i2, m2, max_t, j2, 0, rec_t, rec_i)
        n3, l3 = _stop_test(dyn, v3, t3, i3, m3, max_t, j3, 0, rec_t, rec_i)
        l1 = l1 and lanes > 1
        l2 = l2 and lanes > 2
        l3 = l3 and lanes > 3
        # four lanes written out, as in cast_fan_exact (the test inline, not as a call to _stop_test): each
        # position goes to the record's next slot, kept when it is a candidate (a stop cell short of max range)
        while l0 or l1 or l2 or l3:
            if l0:
                v0, t0, i0, bx0, by0, tx0, ty0 = _lane_advance(code, stride, gx, gy, c0, s0, v0, t0, i0, bx0, by0,
                                                               tx0, ty0, vx0, vy0, sx0, sy0, ox0, oy0)
                rec_t[j, n0] = t0
                rec_i[j, n0] = i0
                n0 += t0 < max_t and v0 == 0
                l0 = (t0 < max_t and v0 != 255 and t0 <= m0 and n0 < STOPS_MAX
                      and not (v0 == 0 and dyn[i0] < 0))
            if l1:
                v1, t1, i1, bx1, by1, tx1, ty1 = _lane_advance(code, stride, gx, gy, c1, s1, v1, t1, i1, bx1, by1,
                                                               tx1, ty1, vx1, vy1, sx1, sy1, ox1, oy1)
                rec_t[j1, n1] = t1
                rec_i[j1, n1] = i1
                n1 += t1 < max_t and v1 == 0
                l1 = (t1 < max_t and v1 != 255 and t1 <= m1 and n1 < STOPS_MAX
                      and not (v1 == 0 and dyn[i1] < 0))
            if l2:
                v2, t2, i2, bx2, by2, tx2, ty2 = _lane_advance(code, stride, gx, gy, c2, s2, v2, t2, i2, bx2, by2,
                                                               tx2, ty2, vx2, vy2, sx2, sy2, ox2, oy2)
                rec_t[j2, n2] = t2
                rec_i[j2, n2] = i2
                n2 += t2 < max_t and v2 == 0
                l2 = (t2 < max_t and v2 != 255 and t2 <= m2 and n2 < STOPS_MAX
                      and not (v2 == 0 and dyn[i2] < 0))
            if l3:
                v3, t3, i3, bx3, by3, tx3, ty3 = _lane_advance(code, stride, gx, gy, c3, s3, v3, t3, i3, bx3, by3,
                                                               tx3, ty3, vx3, vy3, sx3, sy3, ox3, oy3)
                rec_t[j3, n3] = t3
                rec_i[j3, n3] = i3
                n3 += t3 < max_t and v3 == 0
                l3 = (t3 < max_t and v3 != 255 and t3 <= m3 and n3 < STOPS_MAX
                      and not (v3 == 0 and dyn[i3] < 0))
        # a lane ended at max range or the map's edge returns nothing (else: an obstacle, the cut, a full record)
        n_rec[j] = n0
        no_ret[j] = t0 >= max_t or v0 == 255
        if lanes > 1:
            n_rec[j1] = n1
            no_ret[j1] = t1 >= max_t or v1 == 255
        if lanes > 2:
            n_rec[j2] = n2
            no_ret[j2] = t2 >= max_t or v2 == 255
        if lanes > 3:
            n_rec[j3] = n3
            no_ret[j3] = t3 >= max_t or v3 == 255
        j += lanes


@njit(**NJIT)
def _scatter_beliefs(maps, bel, i, belief):
    """Write particle ``i``'s local-map entries, moved forward to now as :func:`cell_belief` does, into
    ``belief`` (D,), which holds the shared belief elsewhere: every lookup is then one load instead of a
    hash probe."""
    keys = maps.keys
    for sl in range(keys.shape[1]):
        k = keys[i, sl]
        if k >= 0:
            belief[k] = _entry_belief(maps, bel, i, sl, k)


@njit(**NJIT)
def _unscatter_beliefs(maps, bel, i, belief):
    """Undo :func:`_scatter_beliefs`: the shared belief again at particle ``i``'s cells."""
    keys = maps.keys
    for sl in range(keys.shape[1]):
        k = keys[i, sl]
        if k >= 0:
            belief[k] = bel.shared[k]


@njit(**NJIT)
def _tail_lik(grid, par, stops, j, start, z, belief, objects):
    """The first-return sum of :func:`_beam_marginal_ll` (before ``+ ε`` and the log) over beam ``j``'s
    recorded candidates ``start … stops.n[j] − 1`` (:func:`cast_fan_stops`), the beam reaching ``start`` with
    mass 1, reading ``z`` [m]; ``belief`` (D,) holds the particle's predicted beliefs
    (:func:`_scatter_beliefs`)."""
    dyn, res, inv_sigma2 = grid.dyn, grid.res_m, par.inv_sigma2
    zmax = grid.max_range_cells * res
    rec_t, rec_i = stops.t, stops.idx
    mass = 1.0
    lik = 0.0
    t_prev = -2.0
    mass_run = 1.0
    q_run = 0.0
    for m in range(start, stops.n[j]):
        t = rec_t[j, m]
        k = dyn[rec_i[j, m]]
        d = z - t * res
        x = d * d * inv_sigma2
        g = 0.0 if x > 746.0 else math.exp(-x)  # exp(-x) is 0.0 in float64 there: skipped, bit for bit
        if k < 0:  # static obstacle: the beam ends here
            return lik + mass * g
        lik, mass, mass_run, q_run, t_prev = _first_return(lik, mass, mass_run, q_run, t_prev, t, belief[k], g,
                                                           objects)
        if mass < 1e-12:
            return lik
    if stops.no_ret[j]:
        d = z - zmax
        lik += mass * math.exp(-d * d * inv_sigma2)
    return lik


@njit(**NJIT)
def _marginal_from_stops(grid, par, stops, j, z, belief, eps, objects):
    """:func:`_beam_marginal_ll` of beam ``j`` from its recorded candidates (:func:`cast_fan_stops`), with
    ``belief`` (D,) the particle's predicted beliefs (:func:`_scatter_beliefs`): the same sums in the same
    order."""
    return math.log(_tail_lik(grid, par, stops, j, 0, z, belief, objects) + eps)


@njit(inline="always", **NJIT)
def _beam_floor(grid, par, z):
    """``(ε, no_return)`` of a reading ``z`` [m]: the floor of its likelihood — ``par.nr_eps`` for a
    no-return reading under ``par.floor_max_range``, else ``par.eps`` — and whether it is such a reading
    (its log-likelihood is then summed apart, so that the sum is the returned readings' plus the floored
    ones')."""
    nr = par.floor_max_range and z >= grid.max_range_m
    return (par.nr_eps if nr else par.eps), nr


@njit(**NJIT)
def _cut_cells(grid, par, ranges):
    """Each beam's cut z + 1.5·d_c [cells]: candidates beyond it are not visited (:func:`_beam_marginal_ll`)."""
    cut_t = np.empty(ranges.size)
    for b in range(ranges.size):
        cut_t[b] = (ranges[b] + 1.5 * par.d_c_m) * grid.cells_per_m
    return cut_t


@njit(**NJIT)
def _off_map_ll(grid, par, ranges):
    """Scan log-likelihood of a particle outside the map: every beam returns nothing (as
    :func:`_beam_marginal_ll`)."""
    zmax = grid.max_range_cells * grid.res_m
    acc = 0.0
    acc_nr = 0.0
    for b in range(ranges.size):
        d = ranges[b] - zmax
        eps, nr = _beam_floor(grid, par, ranges[b])
        ll = math.log(math.exp(-d * d * par.inv_sigma2) + eps)
        if nr:
            acc_nr += ll
        else:
            acc += ll
    return acc + acc_nr


@njit(**NJIT)
def _grid_pose(grid, poses, i):
    """Particle ``i``'s laser pose in grid coordinates: ``(gx, gy, cos θ, sin θ)``."""
    return ((poses[i, 0] - grid.origin_x_m) * grid.cells_per_m, (poses[i, 1] - grid.origin_y_m) * grid.cells_per_m,
            math.cos(poses[i, 2]), math.sin(poses[i, 2]))


@njit(**NJIT)
def _cast_particle(grid, bel, maps, scan, i, cut_t, stops, belief):
    """The first pass of :func:`weigh_marginal` and :func:`weigh_joint` for particle ``i``: every beam's
    candidates (:func:`cast_fan_stops`) and its beliefs scattered into ``belief``.  Returns ``(on_map, gx, gy,
    cos θ, sin θ)``; off the map nothing is cast (:func:`_off_map_ll` is its weight)."""
    gx, gy, ct, st = _grid_pose(grid, scan.poses, i)
    if not (gx >= 0.0 and gx < grid.W and gy >= 0.0 and gy < grid.H):
        return False, gx, gy, ct, st
    cast_fan_stops(grid, gx, gy, ct, st, scan.cos_a, scan.sin_a, cut_t, stops)
    _scatter_beliefs(maps, bel, i, belief)
    return True, gx, gy, ct, st


@njit(**NJIT)
def _marginal_chunk(grid, bel, maps, scan, par, lo, hi, objects, out):
    """:func:`weigh_marginal` / :func:`weigh_objects` for particles ``lo … hi − 1``."""
    cos_a, sin_a, ranges = scan.cos_a, scan.sin_a, scan.ranges_m
    cut_t = _cut_cells(grid, par, ranges)
    B = cos_a.size
    stops = _stop_records(B)
    belief = bel.shared.copy()
    for i in range(lo, hi):
        on_map, gx, gy, ct, st = _cast_particle(grid, bel, maps, scan, i, cut_t, stops, belief)
        if not on_map:
            out[i] = _off_map_ll(grid, par, ranges)
            continue
        acc = 0.0
        acc_nr = 0.0
        for b in range(B):
            z = ranges[b]
            eps, nr = _beam_floor(grid, par, z)
            if stops.n[b] >= STOPS_MAX:  # more candidates than the record holds: cell by cell
                ray = (gx, gy, ct * cos_a[b] - st * sin_a[b], st * cos_a[b] + ct * sin_a[b])
                ll = _beam_marginal_ll(grid, bel, maps, par, i, ray, z, cut_t[b], eps, objects)
            else:
                ll = _marginal_from_stops(grid, par, stops, b, z, belief, eps, objects)
            if nr:
                acc_nr += ll
            else:
                acc += ll
        _unscatter_beliefs(maps, bel, i, belief)
        out[i] = acc + acc_nr


@njit(**NJIT_PARALLEL)
def weigh_marginal(grid, bel, maps, scan, par, out):
    """Scan log-likelihood of every particle, BZ marginalised over its map belief, the cells independent
    (:func:`_beam_marginal_ll`); ``grid.code`` is the free-radius code of static obstacles ∪ all dynamic cells.

    Two passes per particle: its beams' candidates are found four beams at a time (:func:`cast_fan_stops`),
    then weighed with the particle's beliefs, scattered into a dense copy of the shared belief
    (:func:`_scatter_beliefs`, :func:`_marginal_from_stops`); a beam with more than ``STOPS_MAX`` candidates is
    traced again cell by cell.  Equal bit for bit to :func:`_beam_marginal_ll` beam by beam (tested): one
    traversal alone waits on each cell it loads, four in lock step do not."""
    N = scan.poses.shape[0]
    n_chunks = par.n_chunks
    for ch in prange(n_chunks):
        _marginal_chunk(grid, bel, maps, scan, par, (N * ch) // n_chunks, (N * (ch + 1)) // n_chunks, False, out)


@njit(**NJIT_PARALLEL)
def weigh_objects(grid, bel, maps, scan, par, out):
    """:func:`weigh_marginal` with each run of dynamic cells a beam crosses taken as one object that is there
    or not (:func:`_beam_marginal_ll` with ``objects``)."""
    N = scan.poses.shape[0]
    n_chunks = par.n_chunks
    for ch in prange(n_chunks):
        _marginal_chunk(grid, bel, maps, scan, par, (N * ch) // n_chunks, (N * (ch + 1)) // n_chunks, True, out)


# ------------------------------------------------------------------ objects across the scan
@njit(**NJIT)
def _joint_beam(grid, par, stops, j, z, belief, eps, mids, lbuf):
    """Beam ``j`` of :func:`weigh_joint` from its recorded candidates, reading ``z`` [m].  When its first
    candidate is a dynamic cell, of object ``o``, the candidates of ``o`` that come first on the beam are its
    segment: given the object's uniform u the return comes at the segment's first cell whose belief exceeds u,
    else the beam goes on to the rest (the per-beam object marginal :func:`_tail_lik`, from mass 1).  Writes
    ``log(l(u_m) + ε)`` (``eps`` is ε) for every node ``u_m`` of ``mids`` into ``lbuf`` and returns ``(o, 0)``; a
    beam whose first candidate is static, or that has none, returns ``(−1, its log-likelihood)``."""
    dyn, obj, res, inv_sigma2 = grid.dyn, grid.obj, grid.res_m, par.inv_sigma2
    rec_t, rec_i = stops.t, stops.idx
    n = stops.n[j]
    if n == 0 or dyn[rec_i[j, 0]] < 0:
        return -1, math.log(_tail_lik(grid, par, stops, j, 0, z, belief, True) + eps)
    o = obj[dyn[rec_i[j, 0]]]
    s = 1
    while s < n:
        k = dyn[rec_i[j, s]]
        if k < 0 or obj[k] != o:
            break
        s += 1
    rest = _tail_lik(grid, par, stops, j, s, z, belief, True)
    # the first cell above u only moves on as u grows (mids ascend), so each value is logged once
    c = 0
    c_done = -1
    ll = 0.0
    for m in range(mids.size):
        u = mids[m]
        while c < s and belief[dyn[rec_i[j, c]]] <= u:
            c += 1
        if c != c_done:
            lik = rest
            if c < s:
                d = z - rec_t[j, c] * res
                x = d * d * inv_sigma2
                lik = 0.0 if x > 746.0 else math.exp(-x)
            ll = math.log(lik + eps)
            c_done = c
        lbuf[m] = ll
    return o, 0.0


@njit(**NJIT)
def _joint_chunk(grid, bel, maps, scan, par, lo, hi, out):
    """:func:`weigh_joint` for particles ``lo … hi − 1``."""
    cos_a, sin_a, ranges = scan.cos_a, scan.sin_a, scan.ranges_m
    cut_t = _cut_cells(grid, par, ranges)
    B = cos_a.size
    edges = JOINT_EDGES
    M = edges.size - 1
    mids = np.empty(M)
    logw = np.empty(M)
    for m in range(M):
        mids[m] = 0.5 * (edges[m] + edges[m + 1])
        logw[m] = math.log(edges[m + 1] - edges[m])
    n_obj = grid.n_obj
    stops = _stop_records(B)
    belief = bel.shared.copy()
    acc = np.zeros((n_obj, M))
    seen = np.zeros(n_obj, np.bool_)
    olist = np.empty(B, np.int64)
    lbuf = np.empty(M)
    for i in range(lo, hi):
        on_map, gx, gy, ct, st = _cast_particle(grid, bel, maps, scan, i, cut_t, stops, belief)
        if not on_map:
            out[i] = _off_map_ll(grid, par, ranges)
            continue
        tot = 0.0
        n_o = 0
        for b in range(B):
            z = ranges[b]
            eps = _beam_floor(grid, par, z)[0]
            if stops.n[b] >= STOPS_MAX:  # more candidates than the record holds: per beam, cell by cell
                ray = (gx, gy, ct * cos_a[b] - st * sin_a[b], st * cos_a[b] + ct * sin_a[b])
                tot += _beam_marginal_ll(grid, bel, maps, par, i, ray, z, cut_t[b], eps, True)
                continue
            o, ll = _joint_beam(grid, par, stops, b, z, belief, eps, mids, lbuf)
            if o < 0:
                tot += ll
                continue
            if not seen[o]:
                seen[o] = True
                olist[n_o] = o
                n_o += 1
                for m in range(M):
                    acc[o, m] = 0.0
            for m in range(M):
                acc[o, m] += lbuf[m]
        for r in range(n_o):  # each object's factor: log Σ_m w_m Π_b (l_b(u_m) + ε)
            o = olist[r]
            seen[o] = False
            top = -np.inf
            for m in range(M):
                v = logw[m] + acc[o, m]
                if v > top:
                    top = v
            ssum = 0.0
            for m in range(M):
                ssum += math.exp(logw[m] + acc[o, m] - top)
            tot += top + math.log(ssum)
        _unscatter_beliefs(maps, bel, i, belief)
        out[i] = tot


@njit(**NJIT_PARALLEL)
def weigh_joint(grid, bel, maps, scan, par, out):
    """Scan log-likelihood of every particle with each object (``grid.obj`` (D,): object id of each dynamic
    cell, ``grid.n_obj`` ids) there or not for *all* the beams whose first candidate it is.

    :func:`weigh_objects` couples a run of cells along one beam; the 20–40 beams that cross one parked car
    still count its absence 20–40 times over, as if each saw another car.  Here an object's cells are
    occupied where their belief exceeds one uniform u_o shared by every beam (comonotone, as along a beam), so
    the object's factor is ``∫ Π_b (l_b(u) + ε) du`` over the beams b it is first on — one factor (1 − q) for a
    car that is gone, not one per beam.  The integral is the midpoint rule on :data:`JOINT_EDGES`.  Beams meet
    later objects and static cells as in the per-beam object marginal; a beam with more than ``STOPS_MAX``
    candidates is weighed per beam (:func:`_beam_marginal_ll`).  With one beam per object this is
    :func:`weigh_objects` wherever no belief lies inside an interval of the edges."""
    N = scan.poses.shape[0]
    n_chunks = par.n_chunks
    for ch in prange(n_chunks):
        _joint_chunk(grid, bel, maps, scan, par, (N * ch) // n_chunks, (N * (ch + 1)) // n_chunks, out)


@njit(**NJIT_PARALLEL)
def expire_maps(maps, bel, keep_max, counts):
    """Drop expired entries (older than their cell's mixing-time horizon) from every particle; at most
    ``keep_max`` newest stay.  ``counts[i]``: live entries after."""
    keys, pq, tq = maps.keys, maps.pq, maps.tq
    C = keys.shape[1]
    for i in prange(keys.shape[0]):
        scratch = (np.empty(C, np.int32), np.empty(C, np.uint16), np.empty(C, np.uint16))
        counts[i] = lm_compact(keys, pq, tq, i, bel.step, bel.times_s, bel.horizon_s, keep_max, scratch)


# ------------------------------------------------------------------ the table of scan likelihoods
class WeightKernel(NamedTuple):
    """One scan likelihood of :data:`WEIGHT_KERNELS`.

    ``weigh(grid, bel, maps, scan, par, out)`` writes each particle's scan log-likelihood into ``out`` (N,).
    ``candidates``: it traces the code whose stop cells are every dynamic cell (else the cells occupied for
    some particle).  ``fused``: :func:`rbpf_step` computes the same weight in the map update's traversal, so the
    filter weighs and updates in one pass; a fused kernel gets every beam and leaves the no-return readings
    out itself (``par.skip_max_range``), the others get only the beams the weight uses.  A new weight is a
    kernel of this signature and a row here (and its name in :data:`dyngrid.config.RBPF_WEIGHTS`)."""

    weigh: Callable
    candidates: bool
    fused: bool = False
    #: it reads the object ids ``grid.obj`` (:meth:`~dyngrid.rbpf.filter.SharedBelief.object_ids`)
    objects: bool = False


#: The scan likelihoods by :class:`~dyngrid.rbpf.filter.RBPFConfig` ``weight`` (docs/algorithms.md §3).
WEIGHT_KERNELS = {
    "bz": WeightKernel(weigh_bz, candidates=False, fused=True),
    "exact": WeightKernel(weigh_exact, candidates=False),
    "marginal": WeightKernel(weigh_marginal, candidates=True),
    "objects": WeightKernel(weigh_objects, candidates=True),
    "joint": WeightKernel(weigh_joint, candidates=True, objects=True),
}

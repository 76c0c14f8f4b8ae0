"""numba kernels of the RBPF-HMM: ray casting through a particle's predicted map, weighting, map update.

The grids (all with the one-cell frame of :func:`dyngrid.grid.raycast.ray_code`, flattened):

* ``code`` uint8: :func:`dyngrid.rbpf.filter.overlay_code` of the *potentially occupied* cells = static
  occupied ∪ dynamic cells (0 there, 255 on the frame, else 1 + the conservative free radius), so the exact
  sphere tracing skips free space and stops at every cell that may be occupied;
* ``dyn``  int32: the dynamic-cell id ``k`` of each cell, −1 for static cells and the frame.

A cell where the traversal stops is *occupied for particle i* when it is static (``dyn < 0``), or when its
predicted belief exceeds the occupancy threshold (0.6 in the paper): the particle's local-map entry
``(p_s, t_s)`` moved forward to now, ``π + (p_s − π)·exp(−(q_e + q_x)(t − t_s))`` (algorithms.md §1), else
the shared belief ``shared[k]`` (the prior moved forward, the same for all particles).  Free dynamic cells are
passed with Amanatides–Woo steps, exactly as :func:`dyngrid.grid.raycast.cast_cells_exact` does in free space
near obstacles, so on a materialised per-particle map the ranges are identical (tested).

``geom`` = float64 ``[origin_x, origin_y, resolution, max_range]``; ``hmm`` = ``(pi, rate, shared)`` float64
(D,) arrays: stationary occupancy, ``q_e + q_x`` [1/s], and the shared belief now.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit, prange

from dyngrid.config import NJIT, NJIT_PARALLEL
from dyngrid.grid.raycast import TIE_EPS
from dyngrid.rbpf.localmap import PQ_SCALE, lm_compact, lm_delete, lm_put, lm_slot
from dyngrid.sensors.robust import bz_logp

_INF = np.inf

#: Smallest free radius [cells] worth a jump (below it Amanatides–Woo steps are cheaper).
JUMP_MIN = 2


@njit(**NJIT)
def cell_belief(keys, pq, tq, i, k, pi, rate, shared, times, now_t):
    """Predicted P(occupied) of dynamic cell ``k`` for particle ``i`` at ``now_t`` [s]."""
    s = lm_slot(keys, i, k)
    if s < 0:
        return shared[k]
    p = pq[i, s] / PQ_SCALE
    dt = now_t - times[tq[i, s]]
    return pi[k] + (p - pi[k]) * math.exp(-rate[k] * dt)


@njit(**NJIT)
def cast_overlay(code, dyn, stride, H, W, gx, gy, c, s, max_t, keys, pq, tq, i, pi, rate, shared, times,
                 now_t, occ_thresh):
    """Ray parameter [cells] of the first cell occupied for particle ``i`` (or ``max_t``)."""
    if not (gx >= 0.0 and gx < W and gy >= 0.0 and gy < H):
        return max_t
    ix = int(gx)
    iy = int(gy)
    idx = (iy + 1) * stride + ix + 1
    v = code[idx]
    if v == 0:
        k = dyn[idx]
        if k < 0 or cell_belief(keys, pq, tq, i, k, pi, rate, shared, times, now_t) > occ_thresh:
            return 0.0
    stepx = 1 if c > 0.0 else (-1 if c < 0.0 else 0)
    stepy = 1 if s > 0.0 else (-1 if s < 0.0 else 0)
    invx = 1.0 / c if stepx != 0 else 0.0
    invy = 1.0 / s if stepy != 0 else 0.0
    dbx = 1.0 if stepx > 0 else 0.0
    dby = 1.0 if stepy > 0 else 0.0
    didx_y = stepy * stride
    bx = ix + dbx
    by = iy + dby
    tx = (bx - gx) * invx if stepx != 0 else _INF
    ty = (by - gy) * invy if stepy != 0 else _INF
    t = 0.0
    while True:
        if v > JUMP_MIN and v != 255:
            t += v - 1
            if t >= max_t:
                return max_t
            px = gx + t * c
            py = gy + t * s
            if not (px >= 0.0 and px < W and py >= 0.0 and py < H):
                return max_t
            ix = int(px)
            iy = int(py)
            idx = (iy + 1) * stride + ix + 1
            bx = ix + dbx
            by = iy + dby
            if stepx != 0:
                tx = (bx - gx) * invx
            if stepy != 0:
                ty = (by - gy) * invy
            v = code[idx]
            if v == 0:
                k = dyn[idx]
                if k < 0 or cell_belief(keys, pq, tq, i, k, pi, rate, shared, times, now_t) > occ_thresh:
                    return t
            continue
        if tx < ty - TIE_EPS:
            t = tx
            idx += stepx
            bx += stepx
            tx = (bx - gx) * invx
        elif ty < tx - TIE_EPS:
            t = ty
            idx += didx_y
            by += stepy
            ty = (by - gy) * invy
        else:
            t = tx if tx < ty else ty
            idx += stepx + didx_y
            bx += stepx
            by += stepy
            tx = (bx - gx) * invx
            ty = (by - gy) * invy
        if t >= max_t:
            return max_t
        v = code[idx]
        if v == 0:
            k = dyn[idx]
            if k < 0 or cell_belief(keys, pq, tq, i, k, pi, rate, shared, times, now_t) > occ_thresh:
                return t
        elif v == 255:
            return max_t


@njit(**NJIT_PARALLEL)
def weigh_bz(code, dyn, shape, geom, poses, cos_a, sin_a, ranges, keys, pq, tq, hmm, times, now_t,
             occ_thresh, inv_sigma2, c_bz, out):
    """Log-likelihood of the scan for every particle under its predicted map (BZ on range residuals,
    :func:`dyngrid.sensors.robust.bz_logp` with ``c_bz = d_c²/σ²``).

    ``poses`` (N, 3) laser poses; ``ranges`` (B,) measured, capped at max range (a max-range reading is
    compared with the expected range truncated at max range).
    """
    H, W = shape[0], shape[1]
    stride = W + 2
    pi, rate, shared = hmm
    inv = 1.0 / geom[2]
    max_t = geom[3] * inv
    for i in prange(poses.shape[0]):
        x = poses[i, 0]
        y = poses[i, 1]
        ct = math.cos(poses[i, 2])
        st = math.sin(poses[i, 2])
        gx = (x - geom[0]) * inv
        gy = (y - geom[1]) * inv
        acc = 0.0
        for b in range(cos_a.size):
            c = ct * cos_a[b] - st * sin_a[b]
            s = st * cos_a[b] + ct * sin_a[b]
            t = cast_overlay(code, dyn, stride, H, W, gx, gy, c, s, max_t, keys, pq, tq, i, pi, rate,
                             shared, times, now_t, occ_thresh)
            zhat = geom[3] if t >= max_t else min(t * geom[2], geom[3])
            acc += bz_logp(ranges[b] - zhat, inv_sigma2, c_bz)
        out[i] = acc


@njit(**NJIT)
def _beam_exact_ll(code, dyn, prior, stride, H, W, gx, gy, c, s, t_end, hit, keys, pq, tq, i, pi, rate,
                   shared, times, now_t, h_o, h_f):
    """Σ log P(miss) over the cells before the end point + log P(hit) at it, relative to a perfect fit."""
    ll = 0.0
    ix = int(math.floor(gx))
    iy = int(math.floor(gy))
    stepx = 1 if c > 0.0 else (-1 if c < 0.0 else 0)
    stepy = 1 if s > 0.0 else (-1 if s < 0.0 else 0)
    invx = 1.0 / c if stepx != 0 else 0.0
    invy = 1.0 / s if stepy != 0 else 0.0
    bx = ix + (1.0 if stepx > 0 else 0.0)
    by = iy + (1.0 if stepy > 0 else 0.0)
    tx = (bx - gx) * invx if stepx != 0 else _INF
    ty = (by - gy) * invy if stepy != 0 else _INF
    t = 0.0
    lm_f = math.log(1.0 - h_f)
    while True:
        t_next = tx if tx < ty else ty
        if ix < 0 or ix >= W or iy < 0 or iy >= H:
            return ll
        idx = (iy + 1) * stride + ix + 1
        k = dyn[idx]
        if k >= 0:
            p = cell_belief(keys, pq, tq, i, k, pi, rate, shared, times, now_t)
        else:
            p = 1.0 if code[idx] == 0 else prior[iy, ix]
        last = t_next >= t_end
        if last and hit:
            ll += math.log(p * h_o + (1.0 - p) * h_f) - math.log(h_o)
            return ll
        ll += math.log(p * (1.0 - h_o) + (1.0 - p) * (1.0 - h_f)) - lm_f
        if last:
            return ll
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


@njit(**NJIT_PARALLEL)
def weigh_exact(code, dyn, prior, shape, geom, poses, cos_a, sin_a, ranges, keys, pq, tq, hmm, times,
                now_t, h_o, h_f, log_eps, out):
    """Marginal log-likelihood of the scan under each particle's map belief, hit/miss model (§2).

    Per beam: Σ over traversed cells of log P(miss | belief) and log P(hit | belief) at the end cell (none
    for a max-range reading), relative to a perfectly explained beam, then floored like Blake–Zisserman:
    ``log(exp(ll) + ε)``, so one unexplained beam costs at most ``−log ε``.
    """
    H, W = shape[0], shape[1]
    stride = W + 2
    pi, rate, shared = hmm
    inv = 1.0 / geom[2]
    for i in prange(poses.shape[0]):
        ct = math.cos(poses[i, 2])
        st = math.sin(poses[i, 2])
        gx = (poses[i, 0] - geom[0]) * inv
        gy = (poses[i, 1] - geom[1]) * inv
        acc = 0.0
        for b in range(cos_a.size):
            c = ct * cos_a[b] - st * sin_a[b]
            s = st * cos_a[b] + ct * sin_a[b]
            hit = ranges[b] < geom[3]
            t_end = ranges[b] * inv + (0.5 if hit else 0.0)  # as update_maps: hit cell behind the surface
            ll = _beam_exact_ll(code, dyn, prior, stride, H, W, gx, gy, c, s, t_end, hit, keys, pq, tq, i,
                                pi, rate, shared, times, now_t, h_o, h_f)
            m = ll if ll > log_eps else log_eps
            acc += m + math.log1p(math.exp(-abs(ll - log_eps)))
        out[i] = acc


@njit(**NJIT_PARALLEL)
def update_maps(dyn, shape, geom, poses, cos_a, sin_a, ranges, keys, pq, tq, hmm, times, step, window,
                h_o, h_f, store_eps, horizon, keep_max, counts):
    """HMM correction of each particle's dynamic cells with the scan, from the particle's own pose.

    For every beam: the dynamic cells crossed in the last ``window`` [m] before the end point get a miss,
    the end cell a hit (the cell half a cell beyond the measured end point, which lies on the obstacle's
    surface) (max-range readings: misses only, over the last ``window`` before max range).
    Correction (Bayes with P(hit|o) = h_o, P(hit|f) = h_f) applies to the predicted belief; the result is
    stored when it differs from the shared belief by more than ``store_eps``, else the entry is dropped.
    Rows over 3/4 full are compacted first (:func:`lm_compact`).  ``counts`` (N,) receives live entries.
    """
    H, W = shape[0], shape[1]
    stride = W + 2
    pi, rate, shared = hmm
    inv = 1.0 / geom[2]
    now_t = times[step & 0xFFFF]
    C = keys.shape[1]
    limit = (3 * C) // 4
    for i in prange(poses.shape[0]):
        sk = np.empty(C, np.int32)
        sp = np.empty(C, np.uint16)
        st_ = np.empty(C, np.uint16)
        used = 0
        for sl in range(C):
            if keys[i, sl] != -1:
                used += 1
        ct = math.cos(poses[i, 2])
        stn = math.sin(poses[i, 2])
        gx0 = (poses[i, 0] - geom[0]) * inv
        gy0 = (poses[i, 1] - geom[1]) * inv
        for b in range(cos_a.size):
            c = ct * cos_a[b] - stn * sin_a[b]
            s = stn * cos_a[b] + ct * sin_a[b]
            z = ranges[b]
            hit = z < geom[3]
            # the end point lies on the obstacle's surface: the hit cell is the one half a cell behind it
            t_end = z * inv + (0.5 if hit else 0.0)
            t0 = t_end - window * inv
            if t0 < 0.0:
                t0 = 0.0
            gx = gx0 + t0 * c
            gy = gy0 + t0 * s
            ix = int(math.floor(gx))
            iy = int(math.floor(gy))
            stepx = 1 if c > 0.0 else (-1 if c < 0.0 else 0)
            stepy = 1 if s > 0.0 else (-1 if s < 0.0 else 0)
            invx = 1.0 / c if stepx != 0 else 0.0
            invy = 1.0 / s if stepy != 0 else 0.0
            bx = ix + (1.0 if stepx > 0 else 0.0)
            by = iy + (1.0 if stepy > 0 else 0.0)
            tx = t0 + (bx - gx) * invx if stepx != 0 else _INF
            ty = t0 + (by - gy) * invy if stepy != 0 else _INF
            while True:
                if ix < 0 or ix >= W or iy < 0 or iy >= H:
                    break
                t_next = tx if tx < ty else ty
                last = t_next >= t_end
                k = dyn[(iy + 1) * stride + ix + 1]
                if k >= 0:
                    p = cell_belief(keys, pq, tq, i, k, pi, rate, shared, times, now_t)
                    if last and hit:
                        p = p * h_o / (p * h_o + (1.0 - p) * h_f)
                    else:
                        p = p * (1.0 - h_o) / (p * (1.0 - h_o) + (1.0 - p) * (1.0 - h_f))
                    if abs(p - shared[k]) <= store_eps:
                        lm_delete(keys, i, k)
                    else:
                        if used >= limit:
                            used = lm_compact(keys, pq, tq, i, step, times, horizon, limit // 2, sk, sp, st_)
                        if lm_slot(keys, i, k) < 0:
                            used += 1
                        lm_put(keys, pq, tq, i, k, p, step)
                if last:
                    break
                if tx < ty:
                    ix += stepx
                    bx += stepx
                    tx = t0 + (bx - gx) * invx
                else:
                    iy += stepy
                    by += stepy
                    ty = t0 + (by - gy) * invy
        n = 0
        for sl in range(C):
            if keys[i, sl] >= 0:
                n += 1
        counts[i] = n


@njit(**NJIT_PARALLEL)
def expire_maps(keys, pq, tq, step, times, horizon, keep_max, counts):
    """Drop expired entries (older than their cell's mixing-time horizon) from every particle."""
    C = keys.shape[1]
    for i in prange(keys.shape[0]):
        sk = np.empty(C, np.int32)
        sp = np.empty(C, np.uint16)
        st_ = np.empty(C, np.uint16)
        counts[i] = lm_compact(keys, pq, tq, i, step, times, horizon, keep_max, sk, sp, st_)


@njit(**NJIT_PARALLEL)
def expected_ranges(code, dyn, shape, geom, poses, cos_a, sin_a, keys, pq, tq, hmm, times, now_t,
                    occ_thresh, out):
    """Expected range [m] of every beam of every particle under its predicted map, into ``out`` (N, B)."""
    H, W = shape[0], shape[1]
    stride = W + 2
    pi, rate, shared = hmm
    inv = 1.0 / geom[2]
    max_t = geom[3] * inv
    for i in prange(poses.shape[0]):
        ct = math.cos(poses[i, 2])
        st = math.sin(poses[i, 2])
        gx = (poses[i, 0] - geom[0]) * inv
        gy = (poses[i, 1] - geom[1]) * inv
        for b in range(cos_a.size):
            c = ct * cos_a[b] - st * sin_a[b]
            s = st * cos_a[b] + ct * sin_a[b]
            t = cast_overlay(code, dyn, stride, H, W, gx, gy, c, s, max_t, keys, pq, tq, i, pi, rate,
                             shared, times, now_t, occ_thresh)
            out[i, b] = geom[3] if t >= max_t else min(t * geom[2], geom[3])

"""Slow, obviously correct versions of the RBPF-HMM scan likelihoods for testing :mod:`dyngrid.rbpf.kernels`.

Written from the equations on a materialised per-particle map, without the kernels' traversal, jumps,
lock-step casts or hash tables: the cells a ray crosses come from the slab method against every cell of the
grid at once (as :func:`naive_raycast.naive_cast`), sorted by their entry parameter.
"""

from __future__ import annotations

import math

import numpy as np

from naive_raycast import TIE_EPS, _slab


def cells_on_ray(h: int, w: int, gx: float, gy: float, c: float, s: float):
    """Every cell of an ``h × w`` grid the ray ``(gx, gy) + t·(c, s)``, t ≥ 0 [cells], runs through over more
    than ``TIE_EPS``: ``(iy, ix, t_in, t_out)`` sorted by entry (``t_in`` clipped at 0)."""
    iy, ix = np.mgrid[0:h, 0:w]
    iy, ix = iy.ravel(), ix.ravel()
    xlo, xhi = _slab(ix, gx, c)
    ylo, yhi = _slab(iy, gy, s)
    t_in = np.maximum(np.maximum(xlo, ylo), 0.0)
    t_out = np.minimum(xhi, yhi)
    keep = (t_out - t_in) > TIE_EPS
    order = np.argsort(t_in[keep], kind="stable")
    return iy[keep][order], ix[keep][order], t_in[keep][order], t_out[keep][order]


def exact_beam_ll(belief, gx, gy, c, s, t_end, hit, h_o, h_f) -> float:
    """The hit/miss log-likelihood of one beam relative to a perfect fit (docs/algorithms.md §3): each cell
    left before one cell short of the end point ``t_end`` [cells] adds log P(miss | p) − log(1 − h_f); for a
    reading that returned, the most occupied cell among those the ray is in within one cell of the end point
    adds log P(hit | p) − log h_o.  ``belief`` (H, W) is the particle's P(occupied) of every cell."""
    h, w = belief.shape
    iy, ix, t_in, t_out = cells_on_ray(h, w, gx, gy, c, s)
    ll = 0.0
    p_end = 0.0
    for y, x, a, b in zip(iy, ix, t_in, t_out):
        p = belief[y, x]
        if hit and b >= t_end - 1.0:
            if a > t_end + 1.0:
                break
            p_end = max(p_end, p)
            continue
        if not hit and a >= t_end:
            break
        ll += math.log(p * (1.0 - h_o) + (1.0 - p) * (1.0 - h_f)) - math.log(1.0 - h_f)
    if hit:
        ll += math.log(p_end * h_o + (1.0 - p_end) * h_f) - math.log(h_o)
    return ll


def exact_weight(belief, origin, res, max_range, pose, angles, ranges, h_o, h_f, log_eps) -> float:
    """The exact weight of one laser pose: Σ over beams of ``log(exp(ll_b) + ε)``."""
    x, y, th = pose
    gx, gy = (x - origin[0]) / res, (y - origin[1]) / res
    acc = 0.0
    for a, z in zip(angles, ranges):
        ll = exact_beam_ll(belief, gx, gy, math.cos(th + a), math.sin(th + a), z / res, z < max_range, h_o, h_f)
        acc += float(np.logaddexp(ll, log_eps))
    return acc

"""Upper bounds on the marginal scan likelihood, to weigh exactly only the particles whose weight can matter.

The marginal weight of a beam (:func:`dyngrid.rbpf.kernels._beam_marginal_ll`) is

    log(Σ_k w_k·exp(−(z − r_k)²/σ²) + ε),   Σ_k w_k ≤ 1,

a mixture over the candidate first returns k (the cells that may be occupied on the beam, at ranges r_k, and
"no return" at max range).  A mixture is at most its largest term, and the end point E of the reading lies on
the beam, so |z − r_k| is the distance from E to the point where the beam enters cell k: at least the
distance from E to the nearest cell that may be occupied.  With D the Euclidean distance between cell centres
to the nearest such cell (a distance transform of the stop cells, built once per filter), and E at distance e
from the centre of its own cell, that distance is at least ``D − e − res/√2``.  Hence per beam

    ll ≤ log(max(exp(−d²/σ²), exp(−(z − z_max)²/σ²)) + ε),   d = max(0, D(E) − e − res/√2),

and the sum over beams bounds the particle's scan log-likelihood from above.  The same holds for the
"objects" and "joint" weights, which are mixtures of the same per-beam terms.

A particle whose bound, plus its log weight, lies more than Δ below the best exactly weighed particle's
has a normalised weight below e^−Δ times the best one's; :func:`prune_order` picks the particles that must
be weighed exactly.  (The bound of the likelihood field, Thrun, Burgard & Fox, *Probabilistic Robotics*,
§6.4, used here as a certificate for the ray-cast mixture; branch and bound in the manner of Olson's
correlative scan matcher, "Real-time correlative scan matching", ICRA 2009.)
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit, prange

from dyngrid.config import NJIT, NJIT_PARALLEL


def candidate_distance(stop_cells: np.ndarray, resolution: float) -> np.ndarray:
    """Lower bound (H, W) [m] on the distance from any point of each cell to the nearest stop cell of
    ``stop_cells`` (H, W) bool, less the half diagonal of the stop cell: ``D − res/√2`` where D is the
    distance between the cell centres (0 on a stop cell; +inf everywhere on a map without stop cells)."""
    from scipy import ndimage

    mask = np.asarray(stop_cells, dtype=bool)
    if not mask.any():
        return np.full(mask.shape, np.inf)
    d = ndimage.distance_transform_edt(~mask) * float(resolution)
    return np.ascontiguousarray(d - resolution * math.sqrt(0.5))


@njit(**NJIT)
def _beam_bound(dist, H, W, ox, oy, res, x, y, z, zmax, inv_sigma2, eps):
    """Upper bound on one beam's marginal log-likelihood, the reading's end point at (x, y) [m]."""
    gx = (x - ox) / res
    gy = (y - oy) / res
    dz = z - zmax
    g_none = math.exp(-dz * dz * inv_sigma2)
    if not (gx >= 0.0 and gx < W and gy >= 0.0 and gy < H):
        return math.log(1.0 + eps)
    ix = int(gx)
    iy = int(gy)
    ex = (gx - ix - 0.5) * res
    ey = (gy - iy - 0.5) * res
    d = dist[iy, ix] - math.sqrt(ex * ex + ey * ey)
    g = 1.0 if d <= 0.0 else math.exp(-d * d * inv_sigma2)
    return math.log(max(g, g_none) + eps)


@njit(**NJIT_PARALLEL)
def marginal_upper_bounds(dist, geom, poses, cos_a, sin_a, ranges, inv_sigma2, eps, out):
    """Upper bound ``out[i]`` on every particle's marginal scan log-likelihood.

    ``dist`` (H, W) from :func:`candidate_distance`; ``geom`` = ``[origin_x, origin_y, resolution,
    max_range]``; ``poses`` (N, 3) laser poses; beams' (cos, sin) in the laser frame and readings [m] clipped
    to max range.  A particle outside the map gets its exact value (every beam returns nothing), as the
    marginal kernels give it."""
    H, W = dist.shape
    ox, oy, res, zmax = geom[0], geom[1], geom[2], geom[3]
    for i in prange(poses.shape[0]):
        px, py = poses[i, 0], poses[i, 1]
        gx = (px - ox) / res
        gy = (py - oy) / res
        acc = 0.0
        if not (gx >= 0.0 and gx < W and gy >= 0.0 and gy < H):
            for b in range(ranges.size):
                d = ranges[b] - zmax
                acc += math.log(math.exp(-d * d * inv_sigma2) + eps)
            out[i] = acc
            continue
        ct = math.cos(poses[i, 2])
        st = math.sin(poses[i, 2])
        for b in range(ranges.size):
            c = ct * cos_a[b] - st * sin_a[b]
            s = st * cos_a[b] + ct * sin_a[b]
            z = ranges[b]
            acc += _beam_bound(dist, H, W, ox, oy, res, px + z * c, py + z * s, z, zmax, inv_sigma2, eps)
        out[i] = acc


def prune_order(log_w: np.ndarray, bound: np.ndarray, first: int) -> np.ndarray:
    """Particles in the order they are weighed exactly: by ``log_w + bound`` from the highest; the first
    ``first`` of them are weighed before the threshold is known."""
    score = log_w + bound
    return np.argsort(-score, kind="stable")[: max(1, min(first, score.size))]

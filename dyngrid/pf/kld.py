"""KLD-sampling (Fox 2003) and the heaviest-cluster pose estimate (as Nav2 AMCL reports it).

Both work on the same pose histogram: bins of ``bin_xy`` metres in x and y and ``bin_theta`` radians in
heading (AMCL: 0.5 m, 0.5 m, 10°).

KLD-sampling
    Fox, "Adapting the sample size in particle filters through KLD-sampling", IJRR 22(12), 2003, eq. (12):
    with ``k`` bins occupied by the samples drawn so far, the sample count that keeps the Kullback–Leibler
    distance between the sample-based and the true (binned) posterior below ``ε`` with probability ``1 − δ``
    is the Wilson–Hilferty approximation of the χ² quantile::

        n(k) = (k − 1) / (2ε) · (1 − 2/(9(k − 1)) + sqrt(2/(9(k − 1))) · z)³

    where ``z`` is the upper ``1 − δ`` quantile of the standard normal.  As AMCL (``pf_resample_limit``),
    ``z`` is taken as given (``pf_z``, 0.99) and the count is clamped to ``[n_min, n_max]``; ``k ≤ 1`` gives
    ``n_max``.  :func:`kld_resample_indexes` draws a systematic resample of ``n_max`` indexes in random order
    and keeps the shortest prefix of ``j`` draws with ``j ≥ n(k_j)``, ``k_j`` the bins the prefix occupies —
    the sequential stopping rule of Fox's Table 1, vectorised.

Heaviest cluster
    AMCL's ``pf_cluster_stats``: the occupied bins are joined into clusters of face-, edge- or
    corner-adjacent bins (26-neighbourhood; here the heading bins wrap around at ±π, where AMCL's k-d tree
    does not); each cluster gets the weight sum, weighted mean (circular heading) and covariance of its
    particles, and the estimate is the cluster with the largest weight.  For a unimodal set it is the
    weighted mean; for a multimodal one it is the mean of the strongest mode, not a point between modes.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numba import njit

from dyngrid.config import NJIT
from dyngrid.errors import OptionError
from dyngrid.pf.stats import _mean_cov_kernel


@dataclass(frozen=True)
class KLDConfig:
    """KLD-sampling options, with Nav2 AMCL's names and defaults in brackets.

    Parameters
    ----------
    n_min, n_max : int
        Particle count bounds (``min_particles`` 500, ``max_particles`` 2000).
    epsilon : float
        Bound ε on the KL distance (``pf_err`` 0.05).
    z : float
        Standard-normal quantile z of the bound (``pf_z`` 0.99).
    bin_xy : float
        Histogram bin size in x and y [m] (0.5).
    bin_theta : float
        Histogram bin size in heading [rad] (10° = 0.1745).
    """

    n_min: int = 500
    n_max: int = 2000
    epsilon: float = 0.05
    z: float = 0.99
    bin_xy: float = 0.5
    bin_theta: float = math.radians(10.0)

    def __post_init__(self):
        if not (isinstance(self.n_min, (int, np.integer)) and isinstance(self.n_max, (int, np.integer))
                and 1 <= self.n_min <= self.n_max):
            raise OptionError(f"KLD-sampling needs integers 1 <= min_particles <= max_particles, got "
                              f"{self.n_min!r}, {self.n_max!r}")
        if not (0.0 < self.epsilon < 1.0):
            raise OptionError(f"KLD-sampling pf_err must lie in (0, 1), got {self.epsilon!r}")
        if not (math.isfinite(self.z) and self.z > 0.0):
            raise OptionError(f"KLD-sampling pf_z must be > 0, got {self.z!r}")
        if not (self.bin_xy > 0.0 and self.bin_theta > 0.0):
            raise OptionError("KLD-sampling bin sizes must be > 0")


def kld_sample_count(k, epsilon: float = 0.05, z: float = 0.99, n_min: int = 1, n_max: int = 2 ** 62):
    """Fox (2003) eq. (12): particles needed for ``k`` occupied bins, clamped to ``[n_min, n_max]``.

    ``k`` may be an array; ``k ≤ 1`` gives ``n_max`` (AMCL's rule: one bin says nothing about the spread).
    """
    k = np.asarray(k, dtype=np.float64)
    km1 = np.maximum(k - 1.0, 1.0)
    b = 2.0 / (9.0 * km1)
    x = 1.0 - b + np.sqrt(b) * z
    n = np.ceil(km1 / (2.0 * epsilon) * x ** 3)
    n = np.where(k <= 1.0, n_max, n)
    out = np.clip(n, n_min, n_max).astype(np.int64)
    return int(out) if out.ndim == 0 else out


def pose_bins(poses: np.ndarray, bin_xy: float, bin_theta: float) -> np.ndarray:
    """Integer bin coordinates ``(N, 3)`` of the poses (heading bins over [−π, π))."""
    poses = np.asarray(poses, dtype=np.float64)
    nth = max(1, int(math.ceil(2.0 * math.pi / bin_theta)))
    b = np.empty((poses.shape[0], 3), dtype=np.int64)
    b[:, 0] = np.floor(poses[:, 0] / bin_xy)
    b[:, 1] = np.floor(poses[:, 1] / bin_xy)
    th = np.mod(poses[:, 2] + math.pi, 2.0 * math.pi)
    b[:, 2] = np.minimum((th / (2.0 * math.pi) * nth).astype(np.int64), nth - 1)
    return b


def _bin_ids(bins: np.ndarray) -> np.ndarray:
    """One integer per distinct bin (the row's index among the sorted distinct rows)."""
    _, inv = np.unique(bins, axis=0, return_inverse=True)
    return inv.reshape(-1)


def kld_resample_indexes(weights: np.ndarray, poses: np.ndarray, rng: np.random.Generator,
                         config: KLDConfig) -> np.ndarray:
    """Indexes of the new particle set, its size chosen by KLD-sampling (module docstring)."""
    from dyngrid.pf.resample import systematic_resample

    w = np.asarray(weights, dtype=np.float64)
    draws = systematic_resample(w, rng, n=config.n_max)
    draws = draws[rng.permutation(draws.size)]
    ids = _bin_ids(pose_bins(poses[draws], config.bin_xy, config.bin_theta))
    # k_j = number of distinct bins among the first j draws
    first = np.zeros(draws.size, dtype=bool)
    _, pos = np.unique(ids, return_index=True)
    first[pos] = True
    k = np.cumsum(first)
    j = np.arange(1, draws.size + 1)
    need = kld_sample_count(k, config.epsilon, config.z, config.n_min, config.n_max)
    ok = np.flatnonzero(j >= need)
    n = int(ok[0]) + 1 if ok.size else draws.size
    return draws[:n]


@dataclass
class Cluster:
    """One cluster of the particle set: total weight, weighted mean pose and covariance, particle count."""

    weight: float
    mean: np.ndarray
    cov: np.ndarray
    count: int


@njit(**NJIT)
def _find(parent: np.ndarray, i: int) -> int:
    """Union-find root of ``i`` with path halving."""
    while parent[i] != i:
        parent[i] = parent[parent[i]]
        i = parent[i]
    return i


@njit(**NJIT)
def _heaviest_cluster_kernel(poses: np.ndarray, w: np.ndarray, bin_xy: float, nth: int,
                             mean: np.ndarray, cov: np.ndarray) -> tuple:
    """The heaviest cluster of adjacent occupied bins (26-neighbourhood, heading bins wrapping): writes its
    weighted mean (circular heading) and covariance; returns (its weight, its particle count)."""
    n = poses.shape[0]
    ix = np.empty(n, np.int64)
    iy = np.empty(n, np.int64)
    it = np.empty(n, np.int64)
    two_pi = 2.0 * math.pi
    for i in range(n):
        ix[i] = int(math.floor(poses[i, 0] / bin_xy))
        iy[i] = int(math.floor(poses[i, 1] / bin_xy))
        th = (poses[i, 2] + math.pi) % two_pi
        k = int(th / two_pi * nth)
        it[i] = k if k < nth else nth - 1
    x0 = ix.min()
    y0 = iy.min()
    sy = iy.max() - y0 + 1
    sx = ix.max() - x0 + 1
    key = np.empty(n, np.int64)
    for i in range(n):
        key[i] = ((ix[i] - x0) * sy + (iy[i] - y0)) * nth + it[i]
    order = np.argsort(key)
    # distinct keys and each particle's bin
    ukeys = np.empty(n, np.int64)
    binof = np.empty(n, np.int64)
    m = 0
    for r in range(n):
        i = order[r]
        if m == 0 or key[i] != ukeys[m - 1]:
            ukeys[m] = key[i]
            m += 1
        binof[i] = m - 1
    ukeys = ukeys[:m]
    parent = np.arange(m)
    for b in range(m):
        kb = ukeys[b]
        bt = kb % nth
        rest = kb // nth
        by = rest % sy
        bx = rest // sy
        for dx in range(-1, 2):
            nx = bx + dx
            if nx < 0 or nx >= sx:
                continue
            for dy in range(-1, 2):
                ny = by + dy
                if ny < 0 or ny >= sy:
                    continue
                for dt in range(-1, 2):
                    if dx == 0 and dy == 0 and dt == 0:
                        continue
                    nt = (bt + dt) % nth
                    kk = (nx * sy + ny) * nth + nt
                    j = np.searchsorted(ukeys, kk)
                    if j < m and ukeys[j] == kk:
                        ra = _find(parent, b)
                        rb = _find(parent, j)
                        if ra != rb:
                            parent[ra] = rb
    wsum = np.zeros(m)
    for i in range(n):
        wsum[_find(parent, binof[i])] += w[i]
    best = 0
    for b in range(m):
        if wsum[b] > wsum[best]:
            best = b
    root = best
    tw = wsum[root]
    idx = np.empty(n, np.int64)
    cnt = 0
    for i in range(n):
        if _find(parent, binof[i]) == root:
            idx[cnt] = i
            cnt += 1
    idx = idx[:cnt]
    sub = poses[idx]
    ws = np.full(cnt, 1.0 / cnt) if tw <= 0.0 else w[idx] / tw
    _mean_cov_kernel(sub, ws, mean, cov)
    return tw, cnt


def heaviest_cluster(poses: np.ndarray, weights: np.ndarray, bin_xy: float = 0.5,
                     bin_theta: float = math.radians(10.0)) -> Cluster:
    """The heaviest cluster of the particle set (module docstring) in one numba pass (what MCL reports)."""
    p = np.ascontiguousarray(poses, dtype=np.float64)
    w = np.ascontiguousarray(weights, dtype=np.float64)
    if p.ndim != 2 or p.shape[1] != 3 or w.shape != (p.shape[0],) or p.shape[0] == 0:
        raise OptionError(f"heaviest_cluster needs poses (N, 3) and weights (N,), got {p.shape}, {w.shape}")
    nth = max(1, int(math.ceil(2.0 * math.pi / bin_theta)))
    mean = np.empty(3)
    cov = np.empty((3, 3))
    tw, cnt = _heaviest_cluster_kernel(p, w, float(bin_xy), nth, mean, cov)
    return Cluster(float(tw), mean, cov, int(cnt))

"""Plain-numpy oracles for the particle-filter pieces (motion model, resampling, pose statistics).

Slow and obviously correct; the numba kernels in ``dyngrid.motion`` and ``dyngrid.pf`` are tested against them.
"""

from __future__ import annotations

import math

import numpy as np


def wrap(a):
    return (np.asarray(a, dtype=float) + np.pi) % (2 * np.pi) - np.pi


def decompose(o0, o1, min_trans=0.01):
    """Table 5.6 lines 2-4 with AMCL's pure-rotation rule."""
    dx, dy = o1[0] - o0[0], o1[1] - o0[1]
    trans = math.hypot(dx, dy)
    rot1 = 0.0 if trans < min_trans else float(wrap(math.atan2(dy, dx) - o0[2]))
    rot2 = float(wrap(o1[2] - o0[2] - rot1))
    return rot1, trans, rot2


def noise_rot(r):
    return min(abs(r), abs(float(wrap(r - math.pi))))


def variances(rot1, trans, rot2, alphas):
    a1, a2, a3, a4 = alphas
    r1, r2 = noise_rot(rot1), noise_rot(rot2)
    return (a1 * r1 ** 2 + a2 * trans ** 2,
            a3 * trans ** 2 + a4 * (r1 ** 2 + r2 ** 2),
            a1 * r2 ** 2 + a2 * trans ** 2)


def sample_odometry(poses, o0, o1, alphas, normals, min_trans=0.01):
    """Table 5.6, one particle at a time."""
    rot1, trans, rot2 = decompose(o0, o1, min_trans)
    v1, vt, v2 = variances(rot1, trans, rot2, alphas)
    out = np.empty_like(poses, dtype=float)
    for i, (x, y, th) in enumerate(poses):
        r1 = rot1 - math.sqrt(v1) * normals[i, 0]
        tr = trans - math.sqrt(vt) * normals[i, 1]
        r2 = rot2 - math.sqrt(v2) * normals[i, 2]
        out[i] = (x + tr * math.cos(th + r1), y + tr * math.sin(th + r1), float(wrap(th + r1 + r2)))
    return out


def systematic_indexes(weights, u0):
    """Table 4.4 (low-variance sampler) written the textbook way."""
    n = len(weights)
    out = np.empty(n, dtype=np.int64)
    c = weights[0]
    i = 0
    for m in range(n):
        u = (u0 + m) / n
        while u >= c and i < n - 1:
            i += 1
            c += weights[i]
        out[m] = i
    return out


def weighted_mean_pose(poses, w):
    w = np.asarray(w, float) / np.sum(w)
    x = float(np.sum(w * poses[:, 0]))
    y = float(np.sum(w * poses[:, 1]))
    th = math.atan2(float(np.sum(w * np.sin(poses[:, 2]))), float(np.sum(w * np.cos(poses[:, 2]))))
    return np.array([x, y, th])


def weighted_cov(poses, w):
    w = np.asarray(w, float) / np.sum(w)
    m = weighted_mean_pose(poses, w)
    c = np.zeros((3, 3))
    for p, wi in zip(poses, w):
        r = np.array([p[0] - m[0], p[1] - m[1], float(wrap(p[2] - m[2]))])
        c += wi * np.outer(r, r)
    return c


class NaiveBZSensor:
    """Blake–Zisserman beam likelihood in plain numpy over a ray caster (test double for the MCL tests).

    ``log p(z | x) = Σ_b log(exp(−d_b²/σ²) + ε)``, ε = exp(−d_c²/σ²), max-range readings skipped.
    """

    def __init__(self, caster, sigma=0.2, crossover=1.0):
        self.caster = self.raycaster = caster
        self.sigma = sigma
        self.log_eps = -(crossover ** 2) / sigma ** 2
        self.calls = 0

    def log_likelihood(self, laser_poses, ranges, angles, beam_mask=None):
        self.calls += 1
        zhat = self.caster.cast(laser_poses, angles)
        return self.log_likelihood_from_expected(zhat, ranges, beam_mask)

    def log_likelihood_from_expected(self, zhat, ranges, beam_mask=None):
        ranges = np.asarray(ranges, float)
        use = ranges < self.caster.max_range
        if beam_mask is not None:
            use &= np.asarray(beam_mask, bool)
        s = (ranges[None, :] - zhat) ** 2 / self.sigma ** 2
        ll = np.logaddexp(-s, self.log_eps)
        return np.sum(ll[:, use], axis=1)


# ------------------------------------------------------------ planted synthetic world (MCL and CLI tests)
RES = 0.1
MAX_RANGE = 10.0


def world_map():
    """12 m × 10 m room, asymmetric furniture; everything else free."""
    from dyngrid.grid.gridmap import GridMap

    p = np.zeros((100, 120), np.float32)
    p[:2, :] = p[-2:, :] = p[:, :2] = p[:, -2:] = 1.0
    p[20:35, 30:38] = 1.0      # box
    p[60:64, 10:50] = 1.0      # long shelf
    p[70:90, 85:88] = 1.0      # partition
    p[15:20, 80:100] = 1.0     # table
    return GridMap(p, RES, (0.0, 0.0, 0.0))


def simulate(gridmap, n_steps=120, seed=0, noise=0.02, obstacle=None):
    """A loop through the room; returns (log, true poses).  ``obstacle``: cell slice set occupied in the
    world rendering only (not in the map).  Odometry: true increments with 5 % / 3 % scale error and noise."""
    from dyngrid.geometry import ominus, oplus
    from dyngrid.grid.raycast import RayCaster
    from dyngrid.io.scanlog import LaserConfig, ScanLog

    rng = np.random.default_rng(seed)
    world = gridmap.prob.copy()
    if obstacle is not None:
        world[obstacle] = 1.0
    caster = RayCaster(gridmap.with_prob(world), max_range=MAX_RANGE)
    corners = np.array([[2.0, 2.0], [10.0, 2.5], [10.0, 5.0], [6.0, 8.0], [2.5, 7.5], [2.0, 2.0]])
    seg = np.linalg.norm(np.diff(corners, axis=0), axis=1)
    s = np.linspace(0, seg.sum(), n_steps)
    cum = np.r_[0, np.cumsum(seg)]
    k = np.clip(np.searchsorted(cum, s, side="right") - 1, 0, len(seg) - 1)
    f = (s - cum[k]) / seg[k]
    xy = corners[k] + f[:, None] * (corners[k + 1] - corners[k])
    d = corners[k + 1] - corners[k]
    th = np.arctan2(d[:, 1], d[:, 0])
    truth = np.column_stack([xy, th])
    odom = np.zeros_like(truth)
    odom[0] = [0.0, 0.0, 0.3]
    for i in range(1, n_steps):
        inc = ominus(truth[i - 1], truth[i])
        inc = inc * [1.05, 1.05, 1.03] + rng.normal(0, [0.01, 0.01, 0.01])
        odom[i] = oplus(odom[i - 1], inc)
    angles = np.linspace(-math.pi / 2, math.pi / 2, 181)
    ranges = np.empty((n_steps, angles.size))
    for i in range(n_steps):
        r = caster.cast(truth[i:i + 1], angles)[0]
        r = np.where(r < MAX_RANGE, r + rng.normal(0, noise, r.size), MAX_RANGE)
        ranges[i] = np.clip(r, 0.0, MAX_RANGE)
    laser = LaserConfig(angles.size, -math.pi / 2, math.pi / 180, MAX_RANGE, (0.0, 0.0, 0.0))
    t = 100.0 + 0.5 * np.arange(n_steps)
    log = ScanLog(timestamps=t, ranges=ranges, odom=odom, pose=odom.copy(), laser=laser,
                  logger_timestamps=t - 100.0, true_pose=truth, source="synthetic")
    return log, truth


# ----------------------------------------------------------------------- particle clusters (AMCL)
_NEIGHBOURS = np.array([(a, b, c) for a in (-1, 0, 1) for b in (-1, 0, 1) for c in (-1, 0, 1)
                        if (a, b, c) != (0, 0, 0)], dtype=np.int64)


def particle_clusters(poses: np.ndarray, weights: np.ndarray, bin_xy: float = 0.5,
                      bin_theta: float = math.radians(10.0)) -> list:
    """Oracle of :func:`dyngrid.pf.kld.heaviest_cluster`: every cluster of adjacent occupied bins (26-neighbourhood,
    heading bins wrapping), heaviest first, by scipy's connected components and the pose statistics of
    :mod:`dyngrid.pf.stats`."""
    from dyngrid.pf.kld import Cluster, pose_bins
    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import connected_components

    from dyngrid.pf.stats import weighted_mean_and_covariance

    poses = np.asarray(poses, dtype=np.float64)
    w = np.asarray(weights, dtype=np.float64)
    if poses.ndim != 2 or poses.shape[1] != 3 or w.shape != (poses.shape[0],) or poses.shape[0] == 0:
        raise OptionError(f"particle_clusters needs poses (N, 3) and weights (N,), got {poses.shape}, {w.shape}")
    nth = max(1, int(math.ceil(2.0 * math.pi / bin_theta)))
    bins = pose_bins(poses, bin_xy, bin_theta)
    uniq, inv = np.unique(bins, axis=0, return_inverse=True)
    inv = inv.reshape(-1)
    m = uniq.shape[0]
    # neighbours by lookup of each shifted bin among the sorted distinct bins (lexicographic keys)
    lo = uniq.min(axis=0) - 1
    span = uniq.max(axis=0) - lo + 2
    span[2] = nth

    def key(b):
        return ((b[:, 0] - lo[0]) * span[1] + (b[:, 1] - lo[1])) * span[2] + b[:, 2]

    keys = key(uniq)
    order = np.argsort(keys)
    sk = keys[order]
    rows, cols = [], []
    for off in _NEIGHBOURS:
        nb = uniq + off
        nb[:, 2] = np.mod(nb[:, 2], nth)
        kk = key(nb)
        p = np.searchsorted(sk, kk)
        p = np.minimum(p, m - 1)
        hit = sk[p] == kk
        rows.append(np.flatnonzero(hit))
        cols.append(order[p[hit]])
    r = np.concatenate(rows)
    c = np.concatenate(cols)
    graph = coo_matrix((np.ones(r.size), (r, c)), shape=(m, m))
    _, label_of_bin = connected_components(graph, directed=False)
    label = label_of_bin[inv]
    out = []
    for lab in np.unique(label):
        sel = label == lab
        ws = float(w[sel].sum())
        if ws > 0.0:
            mean, cov = weighted_mean_and_covariance(poses[sel], w[sel] / ws)
        else:
            mean, cov = weighted_mean_and_covariance(poses[sel], np.full(int(sel.sum()), 1.0 / sel.sum()))
        out.append(Cluster(ws, mean, cov, int(sel.sum())))
    out.sort(key=lambda cl: -cl.weight)
    return out

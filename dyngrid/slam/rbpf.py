"""RBPF grid SLAM in the style of GMapping (Grisetti, Stachniss & Burgard 2007).

Each particle carries a trajectory and an occupancy grid (log-odds, *Probabilistic Robotics* Table 9.1).  On
every update (the laser moved ``linear_update`` [m] or turned ``angular_update`` [rad] since the last one):

0. **Scan-matched odometry** (``scan_odometry``, on by default): before the filter runs, every scan is matched
   by the correlative matcher of :mod:`dyngrid.slam.scanmatch` (Olson 2009) against a local map of the last few
   keyframe scans, starting from the previous scan's pose compounded with the wheel-odometry increment, as the
   incremental front end of :mod:`dyngrid.slam.graph` does; the filter's increments ``u_t`` are taken from this
   corrected trajectory (wheel odometry where a match fails).  Between two scans the wheel odometry is off by
   little, so a small window suffices, whereas between two filter updates (0.5 m apart) it can be off by more
   than a metre, far beyond what hill climbing recovers: the fr079 log's odometry, for one, counts reversing
   as driving forward (its ODOM velocities are negative while the poses advance), an error of twice the
   distance reversed.  Laser odometry as the filter's motion input is common practice with GMapping; it is an
   approximation, since each scan then enters twice (through ``u_t`` and through the map likelihood).
1. **Prediction:** ``x' = x_{t−1} ⊕ u_t`` starts the matcher; ``x' ~ p(x | x_{t−1}, u_t)`` (odometry model,
   PR Table 5.6) is used instead when the match fails.
2. **Scan-matched proposal** (Grisetti et al. 2007, §IV): the scan is matched against the particle's map from
   ``x'`` to the mode ``x*`` by GMapping's greedy hill climbing on the likelihood below (steps halved
   ``halvings`` times); no lookup table is built, so a particle costs no more than its score evaluations; the target
   ``p(z | m, x)·p(x | x', u)`` is evaluated at the ``K`` poses ``x_j`` of a small lattice around ``x*``; its
   mean ``μ = Σ τ_j x_j / η`` and covariance ``Σ = Σ τ_j (x_j − μ)(x_j − μ)ᵀ / η`` (Eq. 13–15) define the
   Gaussian the new pose is drawn from, and the weight is multiplied by ``η = Σ τ_j`` (Eq. 18).  When the
   match fails (score below ``min_score``) the particle keeps ``x'`` and its weight the likelihood there.
3. **Adaptive resampling:** systematic resampling only when ``N_eff = 1/Σ w²`` drops below
   ``resample_threshold · N`` (Eq. 20).
4. **Map update:** the particle integrates the scan from its new pose (Amanatides–Woo traversal).

The likelihood is GMapping's ``p(z | m, x) = Π_k (ε + (1 − ε) exp(−d_k²/2σ²))^{1/gain}`` with ``d_k`` the
distance from end point k to the nearest occupied cell centre within ±``kernel`` cells; ``gain`` flattens it as GMapping's ``ogain`` does
(beams are not independent).

**Memory:** maps are grids of ``tile``×``tile`` cells shared copy-on-write between particles: resampling
copies only the tile directory (a few kB) and increments reference counts; a particle copies a tile the first
time it writes into a shared one.  30 particles on the Intel log need a few hundred tiles each instead of a
full grid each.

Scans between updates get the best particle's pose at the previous update compounded with the (scan-matched)
odometry, with the residual to the next update spread linearly (SE(2) interpolation of the correction).

References
----------
G. Grisetti, C. Stachniss, W. Burgard, "Improved techniques for grid mapping with Rao-Blackwellized particle
filters", IEEE Transactions on Robotics 23(1), 2007.  M. Montemerlo et al., "FastSLAM", AAAI 2002.
E. Olson, "Real-time correlative scan matching", ICRA 2009.
"""

from __future__ import annotations

import time
from dataclasses import asdict, dataclass

import numpy as np
from numba import njit

from dyngrid.config import NJIT
from dyngrid.errors import InputError, OptionError
from dyngrid.geometry import inverse, oplus, ominus, wrap_angle
from dyngrid.grid.traversal import beam_cells
from dyngrid.motion.odometry import OdometryMotionConfig, sample_motion_model_odometry
from dyngrid.pf.resample import neff, systematic_resample
from dyngrid.slam.scanmatch import local_map_table, match, scan_points


@dataclass(frozen=True)
class RBPFOptions:
    """Options of :func:`rbpf_slam` (defaults after GMapping's: 30 particles, 0.05 m, N_eff < N/2)."""

    particles: int = 30
    resolution: float = 0.05
    tile: int = 32
    linear_update: float = 0.5
    angular_update: float = 0.25
    use_range: float = 15.0
    sigma: float = 0.05
    kernel: int = 1                        # GMapping kernelSize: cells searched around each end point
    step: tuple = (0.05, 0.05)             # initial hill-climbing steps [m], [rad] (then halved)
    halvings: int = 5
    min_score: float = 0.3                 # mean exp(−d²/2σ²) below which the match counts as failed
    lattice: tuple = (0.01, 0.01, 0.005)   # half-spacing of the 3×3×3 proposal lattice [m, m, rad]
    eps: float = 0.05
    gain: float = 8.0
    beams: int = 90                        # end points used (evenly spaced over the valid beams)
    resample_threshold: float = 0.5
    relocation: tuple = (2.0, 1.5)         # a step between two scans beyond this [m, rad] is a relocation
    l_occ: float = 0.85
    l_free: float = -0.4
    l_min: float = -2.0
    l_max: float = 3.5
    occ_logodds: float = 0.5
    motion: tuple = (0.05, 0.05, 0.05, 0.05)  # alpha1..alpha4 of PR Table 5.6 for the prediction
    motion_sigma: tuple = (0.05, 0.05, 0.03)  # Gaussian motion prior around x' in the proposal
    scan_odometry: bool = True             # u_t from scan-matched odometry (see scan_odometry()), else wheels
    scan_odometry_window: tuple = (0.3, 0.3, 0.2)  # correlative search half-widths per scan [m, m, rad]
    scan_odometry_min_score: float = 0.25  # below: that scan keeps the wheel-odometry increment
    scan_odometry_keyframes: int = 5       # keyframe scans in the local map matched against
    scan_odometry_keyframe: tuple = (0.25, 0.2)  # a scan becomes a keyframe after this motion [m, rad]

    def __post_init__(self):
        if self.particles < 1:
            raise OptionError(f"particles must be >= 1, got {self.particles}")
        if self.resolution <= 0 or self.tile < 4:
            raise OptionError("resolution must be > 0 and tile >= 4")

    def as_dict(self) -> dict:
        return asdict(self)


# ------------------------------------------------------------------------------------------------ kernels
@njit(**NJIT)
def _scan_cells(pose, angles, ranges, max_range, ox, oy, inv_res, width, height, buf):
    """Miss cells (into ``buf``) and hit cells of a scan; returns (n_miss, hits array)."""
    pos = 0
    hits = np.empty(angles.shape[0], dtype=np.int64)
    nh = 0
    for b in range(angles.shape[0]):
        n, hit = beam_cells(pose[0], pose[1], pose[2] + angles[b], ranges[b], max_range, 0.0, ox, oy,
                            inv_res, width, height, buf, pos, True)
        pos += n
        if hit >= 0:
            hits[nh] = hit
            nh += 1
    return pos, hits[:nh]


@njit(**NJIT)
def _apply(pool, directory, cells, delta, width, tile, ntx, lmin, lmax):
    """Add ``delta`` to the log-odds of flat ``cells`` through the tile ``directory`` (tiles must exist)."""
    for q in range(cells.shape[0]):
        c = cells[q]
        ix = c % width
        iy = c // width
        t = directory[iy // tile, ix // tile]
        v = pool[t, iy % tile, ix % tile] + delta
        if v < lmin:
            v = lmin
        elif v > lmax:
            v = lmax
        pool[t, iy % tile, ix % tile] = v


@njit(**NJIT)
def _gather(pool, directory, ix0, iy0, w, h, tile, out):
    """Dense log-odds window ``out (h, w)`` starting at cell (ix0, iy0); missing tiles read 0."""
    nty, ntx = directory.shape
    for a in range(h):
        iy = iy0 + a
        for b in range(w):
            ix = ix0 + b
            v = 0.0
            if 0 <= iy and 0 <= ix:
                ty = iy // tile
                tx = ix // tile
                if ty < nty and tx < ntx:
                    t = directory[ty, tx]
                    if t >= 0:
                        v = pool[t, iy % tile, ix % tile]
            out[a, b] = v


@njit(**NJIT)
def _cell_logodds(pool, directory, tile, width, height, ix, iy):
    if ix < 0 or iy < 0 or ix >= width or iy >= height:
        return 0.0
    t = directory[iy // tile, ix // tile]
    if t < 0:
        return 0.0
    return pool[t, iy % tile, ix % tile]


@njit(**NJIT)
def _score_poses(pool, directory, tile, width, height, ox, oy, res, pts, poses, sigma, eps, gain,
                 occ, kernel, want_ll=True):
    """GMapping's likelihood per pose: for every end point the distance ``d`` to the nearest occupied cell
    centre within ±``kernel`` cells; returns ``(Σ exp(−d²/2σ²), Σ log(ε + (1−ε) exp(−d²/2σ²)) / gain)``."""
    P = poses.shape[0]
    score = np.zeros(P)
    loglik = np.zeros(P)
    inv2s2 = 0.5 / (sigma * sigma)
    far = (kernel + 1) * res
    for q in range(P):
        c = np.cos(poses[q, 2])
        s = np.sin(poses[q, 2])
        tot = 0.0
        ll = 0.0
        for i in range(pts.shape[0]):
            x = poses[q, 0] + c * pts[i, 0] - s * pts[i, 1]
            y = poses[q, 1] + s * pts[i, 0] + c * pts[i, 1]
            ix = int(np.floor((x - ox) / res))
            iy = int(np.floor((y - oy) / res))
            best = far * far
            for a in range(-kernel, kernel + 1):
                for b in range(-kernel, kernel + 1):
                    if _cell_logodds(pool, directory, tile, width, height, ix + a, iy + b) > occ:
                        dx = ox + (ix + a + 0.5) * res - x
                        dy = oy + (iy + b + 0.5) * res - y
                        d2 = dx * dx + dy * dy
                        if d2 < best:
                            best = d2
            g = np.exp(-best * inv2s2)
            tot += g
            if want_ll:
                ll += np.log(eps + (1.0 - eps) * g)
        score[q] = tot
        loglik[q] = ll / gain
    return score, loglik


@njit(**NJIT)
def _hill_climb(pool, directory, tile, width, height, ox, oy, res, pts, start, sigma, occ, kernel,
                step_t, step_r, halvings):
    """GMapping's scan matcher: greedy moves of ±step along x, y, θ; halve the steps when none improves."""
    cur = start.copy()
    one = np.empty((1, 3))
    one[0] = cur
    best = _score_poses(pool, directory, tile, width, height, ox, oy, res, pts, one, sigma, 0.05, 1.0,
                        occ, kernel, False)[0][0]
    st = step_t
    sr = step_r
    n_eval = 1
    for _ in range(halvings):
        improved = True
        while improved:
            improved = False
            cand = np.empty((6, 3))
            for m in range(6):
                cand[m] = cur
            cand[0, 0] += st
            cand[1, 0] -= st
            cand[2, 1] += st
            cand[3, 1] -= st
            cand[4, 2] += sr
            cand[5, 2] -= sr
            sc = _score_poses(pool, directory, tile, width, height, ox, oy, res, pts, cand, sigma, 0.05,
                              1.0, occ, kernel, False)[0]
            n_eval += 6
            m = np.argmax(sc)
            if sc[m] > best:
                best = sc[m]
                cur = cand[m].copy()
                improved = True
        st *= 0.5
        sr *= 0.5
    return cur, best, n_eval


# ------------------------------------------------------------------------------------------ tile maps
class TileMaps:
    """Copy-on-write tiled log-odds grids for a set of particles (see module docstring).

    The grid spans ``width × height`` cells from ``origin`` [m]; ``directory[p]`` maps tile (ty, tx) to a
    tile of ``pool`` (−1: never written, reads log-odds 0 = unknown).
    """

    def __init__(self, n_particles, origin, width, height, resolution, tile):
        self.origin = (float(origin[0]), float(origin[1]))
        self.width, self.height = int(width), int(height)
        self.resolution = float(resolution)
        self.tile = int(tile)
        self.nty = -(-self.height // self.tile)
        self.ntx = -(-self.width // self.tile)
        self.directory = np.full((n_particles, self.nty, self.ntx), -1, dtype=np.int64)
        self.pool = np.zeros((64, self.tile, self.tile), dtype=np.float32)
        self.refcount = np.zeros(64, dtype=np.int64)
        self.free = list(range(63, -1, -1))

    def _alloc(self) -> int:
        if not self.free:
            cap = self.pool.shape[0]
            self.pool = np.concatenate([self.pool, np.zeros_like(self.pool)])
            self.refcount = np.concatenate([self.refcount, np.zeros(cap, dtype=np.int64)])
            self.free = list(range(2 * cap - 1, cap - 1, -1))
        return self.free.pop()

    def _release(self, t: int):
        self.refcount[t] -= 1
        if self.refcount[t] == 0:
            self.free.append(int(t))

    def resample(self, idx: np.ndarray):
        """Particle p takes the map of particle ``idx[p]`` (shares its tiles)."""
        new = self.directory[idx].copy()
        used = new[new >= 0]
        np.add.at(self.refcount, used, 1)
        for t in self.directory[self.directory >= 0]:
            self._release(int(t))
        self.directory = new

    def writable(self, p: int, tiles_flat: np.ndarray):
        """Make the tiles ``tiles_flat`` (ty·ntx + tx) of particle p private (allocate or copy)."""
        d = self.directory[p]
        for tf in tiles_flat:
            ty, tx = divmod(int(tf), self.ntx)
            t = d[ty, tx]
            if t < 0:
                n = self._alloc()
                self.pool[n] = 0.0
                self.refcount[n] = 1
                d[ty, tx] = n
            elif self.refcount[t] > 1:
                n = self._alloc()
                self.pool[n] = self.pool[t]
                self.refcount[n] = 1
                self._release(int(t))
                d[ty, tx] = n

    def integrate(self, p, pose, angles, ranges, max_range, opt: RBPFOptions, buf):
        inv = 1.0 / self.resolution
        nm, hits = _scan_cells(np.asarray(pose, dtype=np.float64), angles, ranges, max_range,
                               self.origin[0], self.origin[1], inv, self.width, self.height, buf)
        miss = buf[:nm]
        cells = np.concatenate([miss, hits])
        if cells.size == 0:
            return
        tiles = np.unique((cells // self.width) // self.tile * self.ntx + (cells % self.width) // self.tile)
        self.writable(p, tiles)
        _apply(self.pool, self.directory[p], miss, opt.l_free, self.width, self.tile, self.ntx,
               opt.l_min, opt.l_max)
        _apply(self.pool, self.directory[p], hits, opt.l_occ, self.width, self.tile, self.ntx,
               opt.l_min, opt.l_max)

    def window(self, p, cx, cy, half):
        """Dense log-odds (h, w) of particle p around (cx, cy) [m] ± half [m], and its origin [m]."""
        r = self.resolution
        ix0 = int(np.floor((cx - half - self.origin[0]) / r))
        iy0 = int(np.floor((cy - half - self.origin[1]) / r))
        n = int(np.ceil(2 * half / r))
        out = np.empty((n, n), dtype=np.float32)
        _gather(self.pool, self.directory[p], ix0, iy0, n, n, self.tile, out)
        return out, (self.origin[0] + ix0 * r, self.origin[1] + iy0 * r)

    def full(self, p):
        out = np.empty((self.height, self.width), dtype=np.float32)
        _gather(self.pool, self.directory[p], 0, 0, self.width, self.height, self.tile, out)
        return out

    def tiles_in_use(self) -> int:
        return int((self.refcount > 0).sum())


@dataclass
class RBPFResult:
    """poses : (N, 3) robot poses of every scan (best particle); update_scans : scan indices of the updates;
    logodds : (H, W) best particle's map; origin, resolution : its geometry; stats : counts and timings."""

    poses: np.ndarray
    update_scans: np.ndarray
    logodds: np.ndarray
    origin: tuple
    resolution: float
    stats: dict

    def gridmap(self):
        from dyngrid.grid.gridmap import GridMap

        p = 1.0 - 1.0 / (1.0 + np.exp(self.logodds.astype(np.float64)))
        p = np.where(self.logodds == 0, np.nan, p)
        return GridMap(p.astype(np.float32), self.resolution, (self.origin[0], self.origin[1], 0.0))


def scan_odometry(log, options: RBPFOptions | None = None):
    """Scan-matched laser odometry: world laser poses ``(N, 3)`` of all scans and the number of failed matches.

    Scan ``k`` is matched (correlative branch-and-bound search plus Gauss–Newton refinement, Olson 2009; see
    :func:`dyngrid.slam.scanmatch.match`) inside ``scan_odometry_window`` around ``L_{k−1} ⊕ (o_{k−1} ⊖ o_k)``
    (``o``: wheel odometry) against the likelihood field of the last ``scan_odometry_keyframes`` keyframe scans
    placed at their matched poses; a scan becomes a keyframe once it is ``scan_odometry_keyframe`` away from
    the last one.  A match scoring below ``scan_odometry_min_score`` (or a scan with fewer than 10 end points)
    keeps the wheel-odometry guess.  The trajectory starts at the first wheel-odometry pose.
    """
    opt = options or RBPFOptions()
    odo = log.laser_poses("odom")
    angles = log.laser.angles
    maxr = float(log.laser.max_range)
    n = len(log)
    out = np.empty((n, 3))
    out[0] = odo[0]
    key_pose = [odo[0].copy()]
    key_pts = [scan_points(log.ranges[0], angles, maxr, use_range=opt.use_range)]
    K = max(1, int(opt.scan_odometry_keyframes))

    def table():
        return local_map_table(key_pose[-K:], key_pts[-K:], opt.resolution, opt.sigma)

    tab = table()
    failures = 0
    for k in range(1, n):
        guess = oplus(out[k - 1], ominus(odo[k - 1], odo[k]))
        pts = scan_points(log.ranges[k], angles, maxr, use_range=opt.use_range)
        out[k] = guess
        if tab is not None and len(pts) >= 10:
            m = match(tab, pts, guess, window=opt.scan_odometry_window)
            if m.score >= opt.scan_odometry_min_score:
                out[k] = m.pose
            else:
                failures += 1
        else:
            failures += 1
        d = ominus(key_pose[-1], out[k])
        kd, ka = opt.scan_odometry_keyframe
        if np.hypot(d[0], d[1]) >= kd or abs(d[2]) >= ka:
            key_pose.append(out[k].copy())
            key_pts.append(pts)
            key_pose, key_pts = key_pose[-K:], key_pts[-K:]
            tab = table()
    return out, failures


def _lattice(h):
    g = np.array(np.meshgrid([-1, 0, 1], [-1, 0, 1], [-1, 0, 1], indexing="ij")).reshape(3, -1).T
    return g * np.asarray(h, dtype=float)


def rbpf_slam(log, options: RBPFOptions | None = None, seed=0, progress=None) -> RBPFResult:
    """GMapping-style RBPF SLAM over a :class:`~dyngrid.io.scanlog.ScanLog`; ``seed`` int or Generator."""
    opt = options or RBPFOptions()
    rng = seed if isinstance(seed, np.random.Generator) else np.random.default_rng(seed)
    n = len(log)
    if n < 2:
        raise InputError(f"need at least 2 scans for SLAM, got {n}", log.source, field="scans")
    t_start = time.perf_counter()
    N = opt.particles
    angles = log.laser.angles
    t0 = time.perf_counter()
    # ``odo``: the laser poses whose increments drive the filter (scan-matched or wheel odometry)
    if opt.scan_odometry:
        odo, so_failures = scan_odometry(log, opt)
    else:
        odo, so_failures = log.laser_poses("odom"), 0
    t_so = time.perf_counter() - t0
    offset = np.asarray(log.laser.offset, dtype=float)
    maxr = float(log.laser.max_range)
    use_r = min(opt.use_range, maxr)
    # Grid bounds: the building cannot be farther from the start than the odometry ever gets plus the
    # sensor range (odometry drift bends the path, it does not lengthen it).
    reach = float(np.max(np.hypot(odo[:, 0] - odo[0, 0], odo[:, 1] - odo[0, 1]))) + use_r + 2.0
    side = int(np.ceil(2 * reach / opt.resolution))
    origin = (odo[0, 0] - reach, odo[0, 1] - reach)
    maps = TileMaps(N, origin, side, side, opt.resolution, opt.tile)
    buf = np.empty(angles.size * (int(2 * use_r / opt.resolution) + 8), dtype=np.int64)
    motion = OdometryMotionConfig(*opt.motion)
    lat = _lattice(opt.lattice)
    msig = np.asarray(opt.motion_sigma, dtype=float)

    def clipped(k):
        r = np.array(log.ranges[k], dtype=np.float64)
        r[r > use_r] = maxr  # beyond the used range: treated as no return (no hit, no miss)
        return r

    X = np.tile(odo[0], (N, 1))
    logw = np.zeros(N)
    # trajectory tree: node pose (laser) and parent; particle -> leaf node
    node_pose = [odo[0].copy()]
    node_parent = [-1]
    node_scan = [0]
    leaf = np.zeros(N, dtype=np.int64)
    r0 = clipped(0)
    for p in range(N):
        maps.integrate(p, X[p], angles, r0, maxr, opt, buf)
    updates = [0]
    last = 0
    st = dict(updates=0, resamplings=0, match_failures=0, evaluations=0, scan_odometry_failures=so_failures,
              relocations=0)
    geo = (maps.tile, maps.width, maps.height, maps.origin[0], maps.origin[1], opt.resolution)
    t_match = t_map = 0.0
    for k in range(1, n):
        d = ominus(odo[last], odo[k])
        if np.hypot(d[0], d[1]) < opt.linear_update and abs(d[2]) < opt.angular_update:
            continue
        st["updates"] += 1
        pts_all = scan_points(log.ranges[k], angles, maxr, use_range=use_r)
        pts = pts_all[:: max(1, len(pts_all) // opt.beams)]
        Xmean = oplus(X, d[None, :])
        steps = ominus(odo[last:k], odo[last + 1:k + 1])
        if np.any(np.hypot(steps[:, 0], steps[:, 1]) > opt.relocation[0]) or np.any(
                np.abs(steps[:, 2]) > opt.relocation[1]):
            # a jump no robot drives between two scans: an alignment between sessions (the paper's manually
            # aligned run, ``sessions concat --align truepos``), exact; the odometry model's noise, which grows
            # with the distance, would scatter the particles over tens of metres
            Xp = Xmean.copy()
            st["relocations"] += 1
        else:
            Xp = sample_motion_model_odometry(X, odo[last], odo[k], motion, rng)
        t0 = time.perf_counter()
        for p in range(N):
            if len(pts) < 10:
                X[p] = Xp[p]
                continue
            dirp = maps.directory[p]
            # Grisetti et al. 2007 start the matcher from the odometry prediction x_{t-1} ⊕ u_t; the
            # diversity comes from drawing from the Gaussian proposal around the match.
            xs, best, ne = _hill_climb(maps.pool, dirp, *geo, pts, Xmean[p], opt.sigma, opt.occ_logodds,
                                       opt.kernel, opt.step[0], opt.step[1], opt.halvings)
            st["evaluations"] += ne
            if best / len(pts) < opt.min_score:
                X[p] = Xp[p]
                logw[p] += _score_poses(maps.pool, dirp, *geo, pts, Xp[p][None, :], opt.sigma, opt.eps,
                                        opt.gain, opt.occ_logodds, opt.kernel)[1][0]
                st["match_failures"] += 1
                continue
            xj = xs[None, :] + lat
            ll = _score_poses(maps.pool, dirp, *geo, pts, xj, opt.sigma, opt.eps, opt.gain,
                              opt.occ_logodds, opt.kernel)[1]
            dm = xj - Xmean[p]
            dm[:, 2] = wrap_angle(dm[:, 2])
            lm = -0.5 * np.sum((dm / msig) ** 2, axis=1)
            lt = ll + lm
            mx = lt.max()
            tau = np.exp(lt - mx)
            eta = tau.sum()
            mu = (tau[:, None] * xj).sum(0) / eta
            D = xj - mu
            cov = (tau[:, None, None] * D[:, :, None] * D[:, None, :]).sum(0) / eta
            cov += np.diag(np.square(np.asarray(opt.lattice)) * 1e-2)
            X[p] = rng.multivariate_normal(mu, cov)
            logw[p] += mx + np.log(eta)
        t_match += time.perf_counter() - t0
        X[:, 2] = wrap_angle(X[:, 2])
        for p in range(N):
            node_pose.append(X[p].copy())
            node_parent.append(int(leaf[p]))
            node_scan.append(k)
            leaf[p] = len(node_pose) - 1
        w = np.exp(logw - logw.max())
        w /= w.sum()
        if neff(w) < opt.resample_threshold * N:
            idx = systematic_resample(w, rng)
            X = X[idx].copy()
            leaf = leaf[idx].copy()
            maps.resample(idx)
            logw = np.zeros(N)
            st["resamplings"] += 1
        else:
            logw = np.log(w)
        t0 = time.perf_counter()
        rk = clipped(k)
        for p in range(N):
            maps.integrate(p, X[p], angles, rk, maxr, opt, buf)
        t_map += time.perf_counter() - t0
        updates.append(k)
        last = k
        if progress is not None and st["updates"] % 100 == 0:
            progress(k, n)
    best = int(np.argmax(logw))
    # backtrack the best particle's trajectory
    chain = []
    q = int(leaf[best])
    while q >= 0:
        chain.append(q)
        q = node_parent[q]
    chain = chain[::-1]
    up_scans = np.array([node_scan[q] for q in chain])
    up_poses = np.array([node_pose[q] for q in chain])
    laser = np.empty((n, 3))
    for a in range(len(up_scans)):
        s0 = up_scans[a]
        s1 = up_scans[a + 1] if a + 1 < len(up_scans) else n
        seg = np.arange(s0, s1)
        dr = ominus(odo[s0][None, :], odo[seg])
        laser[seg] = oplus(up_poses[a][None, :], dr)
        if a + 1 < len(up_scans):
            # spread the correction at the next update linearly over the segment
            pred = oplus(up_poses[a], ominus(odo[s0], odo[s1]))
            corr = ominus(pred, up_poses[a + 1])
            f = ((seg - s0) / max(s1 - s0, 1))[:, None]
            laser[seg] = oplus(laser[seg], f * corr[None, :])
    robot = oplus(laser, inverse(offset)[None, :])
    st.update(particles=N, tiles_in_use=maps.tiles_in_use(),
              map_bytes=int(maps.tiles_in_use() * opt.tile * opt.tile * 4),
              full_grid_bytes_per_particle=int(side * side * 4),
              t_scan_odometry=t_so, t_match=t_match, t_map=t_map, t_total=time.perf_counter() - t_start)
    return RBPFResult(poses=robot, update_scans=up_scans, logodds=maps.full(best), origin=maps.origin,
                      resolution=opt.resolution, stats=st)

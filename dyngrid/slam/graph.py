"""Graph SLAM for 2-D laser logs: scan-matching front end, SCGP-verified loop closures, robust LM back end.

Pipeline (Olson 2009 for the front end and the loop-closure verification, Grisetti et al. 2010 for the
graph, Agarwal et al. 2013 for the robust kernel):

1. **Incremental matching.** Every scan is matched (correlative search + refinement,
   :mod:`dyngrid.slam.scanmatch`) against a local map built from the last ``local_keyframes`` keyframes,
   starting from the previous pose compounded with the odometry increment.  When a second prediction (the
   last matched translation scaled to this scan's time step, with the odometry's turn) lies more than half
   the window away from that guess, it is searched too and its match kept when it scores ``fallback_margin``
   higher (``motion_fallback``): odometry that runs backwards or jumps does not pull the scan off the map.  Each matched step is compared with the odometry's
   (reversals, jumps; :func:`odometry_warning`).
2. **Keyframes.** A scan becomes a node when the laser has moved ``keyframe_dist`` [m] or turned
   ``keyframe_angle`` [rad] since the last node; consecutive nodes are joined by their matched relative pose,
   with covariance ``seq_sigma²`` plus the match response's spread beyond the grid floor
   (``seq_match_cov``): large along a featureless hall, so loop closures can correct a slide there.
3. **Loop-closure hypotheses.** For each new node, older nodes that may be within sensor range given the
   dead-reckoning uncertainty (distance below ``loop_radius`` + growth with the path travelled between them)
   are matched against the current local map with a window that grows with that path length; a best match
   on the window's edge is searched again ``loop_widen`` times wider (up to ``loop_window_max``); matches
   scoring at least ``loop_min_score`` become hypotheses.
4. **SCGP.** Hypotheses are pooled; when the pool is large enough (or no new hypothesis arrived for a while)
   the pool is verified by single-cluster spectral partitioning (:mod:`dyngrid.slam.scgp`); accepted ones
   become robust edges (``kernel``: dynamic covariance scaling, or Cauchy) and the whole graph is optimised
   (:mod:`dyngrid.slam.optimize`).  A closure whose final DCS scale is below ``switch_off_scale`` is counted
   as switched off: it disagrees with the rest of the graph and has almost no weight.
5. **Output.** Every scan's pose is its node's optimised pose compounded with the scan's matched offset from
   that node; optionally each scan is re-matched against the final map (``final_refine``).
   :func:`consistency_report` lists every hypothesis, SCGP's decision, the final residual and scale of every
   edge, the odometry check and the laser geometry read from the log.

All poses inside are *laser* poses; :func:`graph_slam` returns robot poses (laser offset removed).
"""

from __future__ import annotations

import time
from dataclasses import asdict, dataclass, field

import numpy as np

from dyngrid.errors import InputError
from dyngrid.geometry import inverse, oplus, ominus, transform_points, wrap_angle
from dyngrid.slam.optimize import edge_errors, optimize_pose_graph
from dyngrid.slam.scanmatch import LookupTable, local_map_table, match, scan_points
from dyngrid.slam.scgp import TrajectoryNoise, consistency_matrix, scgp


@dataclass(frozen=True)
class GraphSlamOptions:
    """Options of :func:`graph_slam` (lengths [m], angles [rad])."""

    incremental: bool = True          # match every scan to the local map (False: odometry only)
    loop_closing: bool = True
    keyframe_dist: float = 0.5
    keyframe_angle: float = 0.5
    use_range: float = 15.0           # readings beyond are not matched
    resolution: float = 0.05          # lookup-table cell [m]
    sigma: float = 0.05               # likelihood-field width [m]
    local_keyframes: int = 10
    inc_window: tuple = (0.25, 0.25, 0.2)  # narrowest incremental window (the error model widens it)
    odo_model: bool = True            # incremental windows from the odometry error model estimated from the log
    odo_model_pairs: int = 200        # consecutive scan pairs matched to estimate it
    odo_model_window: tuple = (1.0, 1.0, 0.5)  # search window of those scan-to-scan matches
    odo_window_sigmas: float = 3.0    # incremental window = this many σ of the step's predicted error
    inc_window_max: tuple = (1.5, 1.5, 0.8)
    inc_min_score: float = 0.25       # below: keep the odometry guess
    inc_widen: float = 1.0            # > 1: best match on the window's edge: search again this much wider
    degenerate_prior: bool = True     # along directions the match leaves open (a hall), the odometry decides
    degenerate_refine: bool = True    # ... and the graph's pose in the final re-matching
    loop_radius: float = 3.0
    loop_radius_growth: float = 0.02  # extra radius per metre travelled between the two nodes
    loop_min_travel: float = 8.0      # only nodes at least this far back along the path
    loop_window: tuple = (0.6, 0.6, 0.25)
    loop_window_growth: tuple = (0.01, 0.01, 0.002)  # per metre travelled, capped by loop_window_max
    loop_window_max: tuple = (2.0, 2.0, 0.6)
    loop_widen: float = 2.0           # best match on the window's edge: search again this much wider (≤ max)
    loop_min_score: float = 0.55
    loop_per_node: int = 4            # hypotheses attempted per new node (nearest visits first)
    loop_neighbors: int = 2           # query = the old node's scan and ±this many neighbour scans
    loop_max_points: int = 200        # query points kept (evenly subsampled) for a loop-closure match
    pool_size: int = 12
    pool_idle: int = 6                # run SCGP when no hypothesis arrived for this many nodes
    scgp_ratio: float = 2.0
    scgp_min_size: int = 2
    noise: TrajectoryNoise = field(default_factory=lambda: TrajectoryNoise(0.01, 0.001, 0.01, 0.002))
    seq_sigma: tuple = (0.02, 0.02, 0.01)  # σ of consecutive-node edges (plus the match's covariance)
    seq_match_cov: bool = True        # add the scan match's covariance (large along a featureless hall)
    loop_sigma_floor: tuple = (0.05, 0.05, 0.02)
    kernel: str = "dcs"               # robust kernel of the loop-closure edges: "dcs" or "cauchy"
    dcs_phi: float = 9.0              # DCS Φ [χ²]; the Cauchy kernel's c is √Φ
    switch_off_scale: float = 0.1     # a closure whose final DCS scale falls below this is switched off
    motion_fallback: bool = True      # also try the constant-velocity guess when it disagrees with odometry
    fallback_margin: float = 0.05     # ... and keep its match when it scores more than this higher
    seq_phi: float = 0.0              # > 0: the sequential edges are robust too (DCS with this Φ)
    final_refine: bool = True
    final_window: tuple = (0.1, 0.1, 0.05)

    def as_dict(self) -> dict:
        d = asdict(self)
        d["noise"] = asdict(self.noise)
        return d


@dataclass(frozen=True)
class OdometryModel:
    """Error of one odometry step (d [m] travelled, θ [rad] turned), per axis:
    ``σ_xy² = xy_per_m²·d² + xy_per_rad²·θ² + xy0²`` and ``σ_θ² = th_per_rad²·θ² + th_per_m²·d² + th0²``
    (the α parameters of Thrun et al.'s odometry model, as σ per metre and per radian).  ``pairs``: scan
    pairs the fit used, of ``sampled``."""

    xy_per_m: float
    xy_per_rad: float
    xy0: float
    th_per_rad: float
    th_per_m: float
    th0: float
    pairs: int = 0
    sampled: int = 0

    def sigma(self, d, theta):
        """(σ_xy [m], σ_θ [rad]) of a step of ``d`` metres and ``theta`` radians."""
        d, th = abs(float(d)), abs(float(theta))
        sxy = np.sqrt((self.xy_per_m * d) ** 2 + (self.xy_per_rad * th) ** 2 + self.xy0 ** 2)
        sth = np.sqrt((self.th_per_rad * th) ** 2 + (self.th_per_m * d) ** 2 + self.th0 ** 2)
        return float(sxy), float(sth)


def _fit_sigma(e2, d, th, rounds: int = 5):
    """Robust fit of ``e2 ≈ a·d² + b·θ² + c`` (a, b, c ≥ 0): non-negative least squares, then refits on the
    residuals within 3σ of the model (reversals and jumps are not the error the windows are for)."""
    from scipy.optimize import nnls

    A = np.column_stack([d ** 2, th ** 2, np.ones_like(d)])
    keep = e2 <= np.percentile(e2, 80)
    coef = np.zeros(3)
    for _ in range(rounds):
        if keep.sum() < 3:
            break
        coef, _ = nnls(A[keep], e2[keep])
        pred = A @ coef
        new = e2 <= 9.0 * np.maximum(pred, 1e-12)
        if np.array_equal(new, keep):
            break
        keep = new
    return np.sqrt(coef), int(keep.sum())


def estimate_odometry_model(odo, pts_scan, opt: "GraphSlamOptions") -> OdometryModel | None:
    """The odometry's error model from the log itself: up to ``opt.odo_model_pairs`` consecutive scan pairs,
    evenly spread over the log, are matched scan to scan in the wide window ``opt.odo_model_window``
    around the odometry step; the differences between the odometry steps and the matched steps are fitted by
    :func:`_fit_sigma`.  ``None`` when fewer than 20 pairs match (too few to fit)."""
    n = len(odo)
    cand = [k for k in range(1, n) if len(pts_scan[k - 1]) >= 20 and len(pts_scan[k]) >= 20]
    if len(cand) < 20:
        return None
    pick = np.unique(np.linspace(0, len(cand) - 1, min(opt.odo_model_pairs, len(cand))).round().astype(int))
    rows = []
    for c in pick:
        k = cand[c]
        u = ominus(odo[k - 1], odo[k])
        tab = local_map_table([np.zeros(3)], [pts_scan[k - 1]], opt.resolution, opt.sigma)
        m = match(tab, pts_scan[k], u, window=opt.odo_model_window)
        if m.score < opt.inc_min_score:
            continue
        # an ambiguous match (a featureless hall: the response spreads along it) says little about the error
        if np.sqrt(np.linalg.eigvalsh(m.covariance[:2, :2]).max()) > 0.1:
            continue
        e = ominus(m.pose, u)
        rows.append((np.hypot(u[0], u[1]), abs(u[2]), e[0] ** 2 + e[1] ** 2, e[2] ** 2))
    if len(rows) < 20:
        return None
    d, th, exy2, eth2 = (np.array(c) for c in zip(*rows))
    (a, b, c0), n_xy = _fit_sigma(0.5 * exy2, d, th)  # per axis: the 2-D error's half
    (bd, bt, ct), n_th = _fit_sigma(eth2, d, th)
    return OdometryModel(xy_per_m=float(a), xy_per_rad=float(b), xy0=float(c0), th_per_rad=float(bt),
                         th_per_m=float(bd), th0=float(ct), pairs=min(n_xy, n_th), sampled=len(pick))


def incremental_window(model: OdometryModel | None, u_odo, opt: "GraphSlamOptions") -> tuple:
    """Half-widths (x, y, θ) of the incremental search around a step ``u_odo``: ``opt.odo_window_sigmas`` σ
    of the model's predicted error, between ``opt.inc_window`` and ``opt.inc_window_max``."""
    if model is None:
        return tuple(opt.inc_window)
    sxy, sth = model.sigma(np.hypot(u_odo[0], u_odo[1]), u_odo[2])
    k = opt.odo_window_sigmas
    lo, hi = opt.inc_window, opt.inc_window_max
    w = np.clip([k * sxy, k * sxy, k * sth], lo, hi)
    return (float(w[0]), float(w[1]), float(w[2]))


@dataclass
class GraphSlamResult:
    """poses : (N, 3) robot poses of every scan; node_scan : (K,) scan index of each node;
    node_poses : (K, 3) laser poses of the nodes; edges : (E, 2) node pairs; loop : (E,) bool;
    stats : counts (hypotheses, accepted, rejected, SCGP runs, closures switched off) and timings [s]."""

    poses: np.ndarray
    node_scan: np.ndarray
    node_poses: np.ndarray
    edges: np.ndarray
    loop: np.ndarray
    stats: dict
    edge_chi2: np.ndarray | None = None    # (E,) final e_ijᵀ Ω_ij e_ij
    edge_scale: np.ndarray | None = None   # (E,) final robust weight factor (1 for sequential edges)
    edge_error: np.ndarray | None = None   # (E, 3) final edge errors (x [m], y [m], θ [rad])
    hypotheses: list = field(default_factory=list)  # (a, b, score, accepted by SCGP) of every hypothesis
    odometry: dict = field(default_factory=dict)    # odometry check (see :func:`graph_slam`)
    odometry_model: OdometryModel | None = None     # the odometry's error model estimated from the log


class _Graph:
    def __init__(self):
        self.i, self.j, self.z, self.info, self.loop = [], [], [], [], []

    def add(self, i, j, z, cov, loop):
        self.i.append(i)
        self.j.append(j)
        self.z.append(np.asarray(z, dtype=float))
        self.info.append(np.linalg.inv(cov))
        self.loop.append(bool(loop))

    def arrays(self):
        return (np.array(self.i), np.array(self.j), np.array(self.z), np.array(self.info),
                np.array(self.loop, dtype=bool))


def _local_table(nodes, pts_list, last, opt: GraphSlamOptions) -> LookupTable:
    lo = max(0, last - opt.local_keyframes + 1)
    return local_map_table(nodes[lo:last + 1], pts_list[lo:last + 1], opt.resolution, opt.sigma)


def _match_spread(cov, resolution: float) -> np.ndarray:
    """(2, 2) spread of a match's translation beyond the grid's discretisation floor (res²/12 per axis):
    near 0 where the scan pins the pose down, large along a featureless hall."""
    extra = np.asarray(cov, dtype=float)[:2, :2] - np.eye(2) * (resolution ** 2 / 12.0)
    w, V = np.linalg.eigh(0.5 * (extra + extra.T))
    return (V * np.maximum(w, 0.0)) @ V.T


def fuse_degenerate(pose, cov, prior, sigma_xy: float, resolution: float) -> np.ndarray:
    """The matched ``pose`` with its translation fused with the ``prior``'s (σ ``sigma_xy`` per axis) as
    two Gaussian estimates: the match counts with its response's spread beyond the grid floor
    (:func:`_match_spread`), so where the scan pins the pose down (spread 0) the match is kept as it is, and
    along a direction the response leaves flat (a featureless hall) the prior decides.  The heading is the
    match's."""
    E = _match_spread(cov, resolution)
    s2 = float(sigma_xy) ** 2
    out = np.array(pose, dtype=float)
    if s2 <= 0.0 or not np.any(E):
        return out
    K = s2 * np.linalg.inv(s2 * np.eye(2) + E)  # weight of the match: I where E = 0
    out[:2] = prior[:2] + K @ (out[:2] - prior[:2])
    return out


def odometry_prior(m, guess, model: OdometryModel | None, u_odo, win, opt: "GraphSlamOptions"):
    """The incremental match ``m`` fused with the odometry's prediction ``guess`` (:func:`fuse_degenerate`), or
    ``None`` when the two disagree where the match is determined (χ² of their difference above
    ``opt.odo_window_sigmas²``: a reversal or a jump, which the match, not the odometry, gets right).  The
    prediction's σ: the odometry's error for the step ``u_odo`` (the fitted model's, else the σ the window
    ``win`` was sized for) plus the previous pose's, known to a grid cell (res²/12)."""
    k = opt.odo_window_sigmas
    if model is not None:
        sxy, sth = model.sigma(np.hypot(u_odo[0], u_odo[1]), u_odo[2])
    else:
        sxy, sth = win[0] / k, win[2] / k
    d = np.array([m.pose[0] - guess[0], m.pose[1] - guess[1], wrap_angle(m.pose[2] - guess[2])])
    chi2 = float(d @ np.linalg.solve(m.covariance + np.diag([sxy ** 2, sxy ** 2, sth ** 2]), d))
    if chi2 > k ** 2:
        return None
    return fuse_degenerate(m.pose, m.covariance, guess, np.sqrt(sxy ** 2 + opt.resolution ** 2 / 12.0),
                           opt.resolution)


def expected_disagreement(k: float) -> float:
    """Fraction of steps whose error, Gaussian with the odometry model's σ, falls outside ±k σ on at least one
    of its three axes: ``1 − (1 − erfc(k/√2))³`` (0.81 % for k = 3).  More reversals and jumps than this
    are more than the model explains: the odometry is unreliable."""
    from math import erfc, sqrt

    return 1.0 - (1.0 - erfc(k / sqrt(2.0))) ** 3


MIN_EXPECTED_DISAGREEMENTS = 3.0  # μ below which the test does not distrust (a burst in the first scans)


def odometry_trusted(disagreements: int, matched: int, expected_fraction: float) -> bool:
    """Whether the odometry so far is as reliable as its error model says: the reversals and jumps among the
    ``matched`` scans are within 3 standard deviations of the count the model explains (Poisson, mean
    μ = ``expected_fraction`` × ``matched``: at most μ + 3√μ).  While it holds, the odometry decides along
    the directions a scan match leaves open (:func:`odometry_prior`); once it fails (an odometry that counts
    reversing as driving forward, jumps) the match alone is kept, as the odometry's direction there cannot be
    checked against the scan.  Until μ reaches :data:`MIN_EXPECTED_DISAGREEMENTS` (370 matched scans at
    0.81 %) the odometry is trusted: with μ near 0 a single burst would fail the test."""
    mu = float(expected_fraction) * int(matched)
    return mu < MIN_EXPECTED_DISAGREEMENTS or int(disagreements) <= mu + 3.0 * np.sqrt(mu)


def odometry_disagrees(u_m, u_odo, model: OdometryModel | None, win, k: float, off_window: bool) -> tuple:
    """``(reversal, jump)`` of one matched step ``u_m`` against the odometry's step ``u_odo``.  A reversal:
    both steps longer than k σ of the step's error (the odometry model's, else ``win``/k: shorter ones have
    no direction above their noise) and pointing apart.  A jump (``off_window``): the match lies on the edge
    of the window ``win`` the model set around the odometry's prediction (k σ, between the floor and the
    cap), or outside it (found by the constant-velocity fallback): the step is off by more than the model's
    k σ allow."""
    dm, do = float(np.hypot(u_m[0], u_m[1])), float(np.hypot(u_odo[0], u_odo[1]))
    sxy = model.sigma(do, u_odo[2])[0] if model is not None else win[0] / k
    rev = dm > k * sxy and do > k * sxy and u_m[0] * u_odo[0] + u_m[1] * u_odo[1] < 0
    return bool(rev), bool(off_window)


def _on_window_edge(pose, center, window, resolution: float) -> np.ndarray:
    """(3,) bool: the axes along which ``pose`` lies on the edge of the search ``window`` around ``center``
    (within two grid cells of it, 0.02 rad in heading)."""
    sh = np.abs(np.array([pose[0] - center[0], pose[1] - center[1], wrap_angle(pose[2] - center[2])]))
    return sh >= np.asarray(window, dtype=float) - np.array([2 * resolution, 2 * resolution, 0.02])


def _rotate_cov(cov, theta):
    c, s = np.cos(theta), np.sin(theta)
    R = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
    return R @ cov @ R.T


def graph_slam(log, options: GraphSlamOptions | None = None, progress=None) -> GraphSlamResult:
    """Run graph SLAM over a :class:`~dyngrid.io.scanlog.ScanLog` (odometry + ranges).

    Parameters
    ----------
    log : ScanLog
    options : GraphSlamOptions
    progress : callable, optional
        Called as ``progress(done, total)`` every 500 scans.
    """
    opt = options or GraphSlamOptions()
    n = len(log)
    if n < 2:
        raise InputError(f"need at least 2 scans for SLAM, got {n}", log.source, field="scans")
    t_start = time.perf_counter()
    angles = log.laser.angles
    odo = log.laser_poses("odom")
    offset = np.asarray(log.laser.offset, dtype=float)
    pts_scan = [scan_points(log.ranges[k], angles, log.laser.max_range, use_range=opt.use_range)
                for k in range(n)]

    nodes = [odo[0].copy()]
    node_scan = [0]
    node_pts = [pts_scan[0]]
    length = [0.0]
    turn = [0.0]
    graph = _Graph()
    scan_node = np.zeros(n, dtype=np.int64)
    scan_rel = np.zeros((n, 3))
    table = _local_table(nodes, node_pts, 0, opt)
    model = estimate_odometry_model(odo, pts_scan, opt) if opt.odo_model and opt.incremental else None
    t_model = time.perf_counter() - t_start
    win_sum = np.zeros(3)
    win_max = np.zeros(3)
    win_n = 0
    P = odo[0].copy()
    pool = []  # (a, b, z, cov)
    score_pool = []  # match score of each pooled hypothesis
    hyps = []  # (a, b, score, accepted by SCGP)
    dt = np.diff(log.timestamps)
    # odometry check: matched laser step against the odometry step
    odo_check = dict(matched=0, reversals=0, jumps=0, fallback=0, worst_jump=0.0,
                     expected_fraction=expected_disagreement(opt.odo_window_sigmas))
    vel = None  # last matched laser step (scan k-1 in the frame of k-2) and its time step
    anchor_len = 0.0  # path length at the newest node of an accepted loop closure
    idle = 0
    st = dict(hypotheses=0, attempted=0, accepted=0, rejected=0, ambiguous_sets=0, scgp_runs=0,
              inc_failures=0, optimizations=0, widened=0, inc_widened=0, inc_fused=0, inc_untrusted=0)
    t_match = t_loop = t_opt = 0.0
    seq_cov = np.diag(np.square(opt.seq_sigma))
    floor_cov = np.diag(np.square(opt.loop_sigma_floor))

    def optimise(final=False):
        nonlocal nodes, t_opt
        t0 = time.perf_counter()
        i, j, z, info, loop = graph.arrays()
        if len(i) == 0:
            return None
        robust, phi = loop, opt.dcs_phi
        if opt.seq_phi > 0:
            robust = np.ones(len(loop), dtype=bool)
            phi = np.where(loop, opt.dcs_phi, opt.seq_phi)
        res = optimize_pose_graph(np.array(nodes), i, j, z, info, robust=robust, max_iter=50 if final else 20,
                                  kernel=opt.kernel, dcs_phi=phi, cauchy_c=np.sqrt(phi))
        nodes = [p for p in res.poses]
        st["optimizations"] += 1
        t_opt += time.perf_counter() - t0
        return res

    def run_scgp():
        nonlocal pool, anchor_len
        a = np.array([h[0] for h in pool])
        b = np.array([h[1] for h in pool])
        z = np.array([h[2] for h in pool])
        cov = np.array([h[3] for h in pool])
        A = consistency_matrix(a, b, z, cov, np.array(nodes), np.array(length), np.array(turn), opt.noise)
        res = scgp(A, ratio=opt.scgp_ratio, min_size=opt.scgp_min_size)
        hyps.extend((int(a[k]), int(b[k]), float(score_pool[k]), bool(res.accepted[k])) for k in range(len(pool)))
        score_pool.clear()
        st["scgp_runs"] += 1
        st["ambiguous_sets"] += int(res.ambiguous)
        acc = int(res.accepted.sum())
        st["accepted"] += acc
        st["rejected"] += len(pool) - acc
        for k in np.nonzero(res.accepted)[0]:
            graph.add(int(a[k]), int(b[k]), z[k], cov[k], loop=True)
        if acc:
            anchor_len = max(anchor_len, max(length[int(b[k])] for k in np.nonzero(res.accepted)[0]))
        pool = []
        return acc

    for k in range(1, n):
        t0 = time.perf_counter()
        u_odo = ominus(odo[k - 1], odo[k])
        guess = oplus(P, u_odo)
        pts = pts_scan[k]
        P_prev = P
        matched = False
        if not opt.incremental:
            P = guess
        elif len(pts) >= 10:
            win = incremental_window(model, u_odo, opt)
            win_sum += win
            win_n += 1
            win_max = np.maximum(win_max, win)
            m = match(table, pts, guess, window=win)
            m2 = m2_guess = None
            if opt.motion_fallback and vel is not None:
                # constant velocity: the last matched translation scaled to this time step, with the
                # odometry's turn (wheel odometry that counts reversing as forward still turns right)
                f = float(np.clip(dt[k - 1] / max(vel[1], 1e-6), 0.0, 3.0))
                cv = oplus(P, np.array([vel[0][0] * f, vel[0][1] * f, u_odo[2]]))
                d = ominus(guess, cv)
                if abs(d[0]) > 0.5 * win[0] or abs(d[1]) > 0.5 * win[1] or abs(d[2]) > 0.5 * win[2]:
                    # searched in the narrowest window: the odometry's error model says nothing about this
                    # guess, and a wide search around an extrapolated pose finds look-alike places
                    m2, m2_guess = match(table, pts, cv, window=tuple(opt.inc_window)), cv
                    if m2.score > m.score + opt.fallback_margin:
                        m = m2
                        odo_check["fallback"] += 1
            from_odometry = m2 is None or m is not m2  # the kept match was searched around the odometry
            if opt.inc_widen > 1.0:
                # the best pose on the window's edge: the step is off by more than the window allowed (an
                # odometry jump); search again wider around the better guess
                base = guess if m2 is None or m is not m2 else m2_guess
                w = np.array(opt.inc_window if m2 is not None and m is m2 else win)
                if np.any(_on_window_edge(m.pose, base, w, opt.resolution)):
                    m4 = match(table, pts, base, window=tuple(w * opt.inc_widen))
                    st["inc_widened"] += 1
                    if m4.score > m.score:
                        m = m4
            if m.score >= opt.inc_min_score:
                off_window = not from_odometry or bool(np.any(_on_window_edge(m.pose, guess, win, opt.resolution)))
                P = m.pose
                if opt.degenerate_prior and from_odometry:
                    if odometry_trusted(odo_check["reversals"] + odo_check["jumps"], odo_check["matched"],
                                        odo_check["expected_fraction"]):
                        fused = odometry_prior(m, guess, model, u_odo, win, opt)
                        if fused is not None:
                            P = fused
                            st["inc_fused"] += 1
                    else:
                        st["inc_untrusted"] += 1
                matched = True
                match_cov = m.covariance
            else:
                P = guess
                st["inc_failures"] += 1
        else:
            P = guess
            st["inc_failures"] += 1
        if matched:
            u_m = ominus(P_prev, P)
            vel = (u_m, float(dt[k - 1]))
            odo_check["matched"] += 1
            rev, jump = odometry_disagrees(u_m, u_odo, model, win, opt.odo_window_sigmas, off_window)
            odo_check["reversals"] += rev
            if jump:
                odo_check["jumps"] += 1
                gap = float(np.hypot(u_m[0] - u_odo[0], u_m[1] - u_odo[1]))
                odo_check["worst_jump"] = max(odo_check["worst_jump"], gap)
        else:
            vel = None
        t_match += time.perf_counter() - t0
        last = len(nodes) - 1
        d = ominus(nodes[last], P)
        if np.hypot(d[0], d[1]) < opt.keyframe_dist and abs(d[2]) < opt.keyframe_angle:
            scan_node[k] = last
            scan_rel[k] = d
            continue
        # ---- new node
        nodes.append(P.copy())
        node_scan.append(k)
        node_pts.append(pts)
        length.append(length[-1] + float(np.hypot(d[0], d[1])))
        turn.append(turn[-1] + abs(float(d[2])))
        cur = len(nodes) - 1
        cov_e = seq_cov
        if opt.seq_match_cov and matched:
            # the response's spread beyond the grid's discretisation floor (res²/12 per axis)
            extra = match_cov - np.diag([opt.resolution ** 2 / 12.0, opt.resolution ** 2 / 12.0, 0.0])
            w, V = np.linalg.eigh(0.5 * (extra + extra.T))
            extra = (V * np.maximum(w, 0.0)) @ V.T
            cov_e = seq_cov + _rotate_cov(extra, -nodes[last][2])
        graph.add(cur - 1, cur, d, cov_e, loop=False)
        scan_node[k] = cur
        scan_rel[k] = 0.0
        table = _local_table(nodes, node_pts, cur, opt)
        # ---- loop-closure hypotheses against the current local map
        t0 = time.perf_counter()
        X = np.array(nodes)
        L = np.array(length)
        # Uncertainty of the relative pose (cur, q) grows with the path between them, but not beyond the path
        # since the current pose was last tied to the map by an accepted loop closure: in a place the robot
        # revisits all day (the parking lot's sessions as one run) the path back to an old node is kilometres
        # long while the drift since the last loop closure is a few metres.
        travel = L[cur] - L
        drift = np.minimum(travel, L[cur] - anchor_len + opt.loop_min_travel)
        dist = np.hypot(X[:, 0] - P[0], X[:, 1] - P[1])
        cand = np.nonzero(opt.loop_closing & (travel >= opt.loop_min_travel)
                          & (dist <= opt.loop_radius + opt.loop_radius_growth * drift))[0]
        new_h = 0
        if cand.size:
            # one candidate per earlier visit (runs of consecutive node indices), nearest visits first
            runs = np.split(cand, np.nonzero(np.diff(cand) > 2)[0] + 1)
            picks = sorted((int(r[np.argmin(dist[r])]) for r in runs), key=lambda q: dist[q])
            for q in picks[:opt.loop_per_node]:
                lo, hi = max(0, q - opt.loop_neighbors), min(cur - 1, q + opt.loop_neighbors)
                qpts = np.vstack([transform_points(ominus(X[q], X[r]), node_pts[r]) for r in range(lo, hi + 1)
                                  if travel[r] >= opt.loop_min_travel * 0.5])
                if len(qpts) < 20:
                    continue
                g = np.minimum(np.array(opt.loop_window) + np.array(opt.loop_window_growth) * drift[q],
                               opt.loop_window_max)
                st["attempted"] += 1
                qpts = qpts[:: max(1, len(qpts) // opt.loop_max_points)]
                mm = match(table, qpts, X[q], window=tuple(g))
                if opt.loop_widen > 1.0:
                    # the best pose on the window's edge: the drift is larger than the error model allowed;
                    # search again with a wider window (the SCGP test still has to pass)
                    edge = _on_window_edge(mm.pose, X[q], g, opt.resolution)
                    wide = np.minimum(g * opt.loop_widen, opt.loop_window_max)
                    if np.any(edge & (wide > g)):
                        st["widened"] += 1
                        m2 = match(table, qpts, X[q], window=tuple(wide))
                        if m2.score > mm.score:
                            mm = m2
                if mm.score < opt.loop_min_score:
                    continue
                zq = ominus(mm.pose, P)  # node cur seen from node q
                cov = _rotate_cov(mm.covariance, -mm.pose[2]) + floor_cov
                pool.append((q, cur, zq, cov))
                score_pool.append(mm.score)
                st["hypotheses"] += 1
                new_h += 1
        idle = 0 if new_h else idle + 1
        t_loop += time.perf_counter() - t0
        if pool and (len(pool) >= opt.pool_size or idle >= opt.pool_idle):
            if run_scgp():
                old = nodes[cur].copy()
                optimise()
                # carry the current pose with its node and rebuild the local map
                P = oplus(nodes[cur], ominus(old, P))
                table = _local_table(nodes, node_pts, cur, opt)
        if progress is not None and k % 500 == 0:
            progress(k, n)
    if pool:
        run_scgp()
    fin = optimise(final=True)
    X = np.array(nodes)
    laser = oplus(X[scan_node], scan_rel)
    t_refine = 0.0
    if opt.final_refine:
        t0 = time.perf_counter()
        world = np.vstack([transform_points(X[q], node_pts[q]) for q in range(len(nodes)) if len(node_pts[q])])
        big = LookupTable.from_points(world, resolution=opt.resolution, sigma=opt.sigma, margin=1.0)
        refine_sigma = min(opt.final_window[0], opt.final_window[1]) / opt.odo_window_sigmas
        for k in range(n):
            if len(pts_scan[k]) >= 10:
                m = match(big, pts_scan[k], laser[k], window=opt.final_window)
                if m.score >= opt.inc_min_score:
                    # the graph's pose is the prior (the window is odo_window_sigmas of its σ): along a hall
                    # the re-match leaves open it stays
                    laser[k] = (fuse_degenerate(m.pose, m.covariance, laser[k], refine_sigma, opt.resolution)
                                if opt.degenerate_refine else m.pose)
        t_refine = time.perf_counter() - t0
    robot = oplus(laser, inverse(offset)[None, :])
    i, j, z, _, loop = graph.arrays()
    if fin is not None:
        chi2, scale = fin.chi2, fin.scale
        err = edge_errors(X, i, j, z)
    else:
        chi2, scale, err = np.zeros(0), np.zeros(0), np.zeros((0, 3))
    bad = odo_check["reversals"] + odo_check["jumps"]
    odo_check["unreliable"] = bool(odo_check["matched"]
                                   and bad > odo_check["expected_fraction"] * odo_check["matched"])
    st.update(switched_off=int(np.sum(loop & (scale < opt.switch_off_scale))) if len(loop) else 0,
              odom_reversals=odo_check["reversals"], odom_jumps=odo_check["jumps"],
              motion_fallbacks=odo_check["fallback"])
    st.update(inc_window_mean=[float(v) for v in win_sum / max(win_n, 1)], inc_window_max=[float(v) for v in win_max])
    st.update(nodes=len(nodes), edges=int(len(i)), loop_edges=int(loop.sum()), t_odometry_model=t_model,
              t_match=t_match, t_loop=t_loop, t_optimize=t_opt, t_refine=t_refine,
              t_total=time.perf_counter() - t_start)
    return GraphSlamResult(poses=robot, node_scan=np.array(node_scan), node_poses=X,
                           edges=np.column_stack([i, j]) if len(i) else np.zeros((0, 2), int),
                           loop=loop, stats=st, edge_chi2=chi2, edge_scale=scale, edge_error=err,
                           hypotheses=hyps, odometry=odo_check, odometry_model=model)


def laser_summary(log) -> dict:
    """Beam count, field of view [deg], maximum range [m] and scan rate [Hz] of a log, from its data."""
    las = log.laser
    dt = np.diff(np.asarray(log.timestamps, dtype=float))
    dt = dt[dt > 0]
    return dict(beams=int(las.num_beams), fov_deg=float(np.degrees(las.angle_increment * (las.num_beams - 1))),
                angle_increment_deg=float(np.degrees(las.angle_increment)), max_range=float(las.max_range),
                scan_rate_hz=float(1.0 / np.median(dt)) if dt.size else None,
                offset=[float(v) for v in las.offset])


def odometry_warning(res: GraphSlamResult) -> str | None:
    """One line when the odometry disagreed with scan matching on many scans, else None."""
    o = res.odometry
    if not o.get("unreliable"):
        return None
    return (f"warning: the odometry looks unreliable: {o['reversals']} reversals and {o['jumps']} jumps against "
            f"scan matching in {o['matched']} matched scans ({100.0 * (o['reversals'] + o['jumps']) / o['matched']:.1f} %, "
            f"its error model explains {100.0 * o['expected_fraction']:.1f} %; worst step {o['worst_jump']:.2f} m off); "
            f"the trajectory follows scan matching there")


def consistency_report(res: GraphSlamResult, log, opt: GraphSlamOptions) -> dict:
    """What the back end kept: every loop-closure hypothesis (SCGP's decision, the final DCS scale and
    residual of the accepted ones), the residuals of the sequential edges, the odometry check and the
    laser geometry read from the log.  Node ``k`` is scan ``node_scan[k]``; times are the scans' stamps."""
    ts = np.asarray(log.timestamps, dtype=float)
    ns = res.node_scan
    loop = res.loop
    e = res.edges
    key = {}
    for m in np.nonzero(loop)[0]:
        key[(int(e[m, 0]), int(e[m, 1]))] = m
    closures = []
    for a, b, score, acc in res.hypotheses:
        row = dict(node_a=a, node_b=b, scan_a=int(ns[a]), scan_b=int(ns[b]), t_a=float(ts[ns[a]]),
                   t_b=float(ts[ns[b]]), score=score, scgp_accepted=acc)
        m = key.get((a, b)) if acc else None
        if m is not None and len(res.edge_chi2):
            row.update(chi2=float(res.edge_chi2[m]), scale=float(res.edge_scale[m]),
                       error=[float(v) for v in res.edge_error[m]],
                       switched_off=bool(res.edge_scale[m] < opt.switch_off_scale))
        closures.append(row)
    seq = ~loop
    edges = [[int(e[m, 0]), int(e[m, 1]), bool(loop[m]), float(res.edge_chi2[m]), float(res.edge_scale[m])]
             for m in range(len(loop))] if len(res.edge_chi2) else []
    chi_seq = res.edge_chi2[seq] if len(res.edge_chi2) else np.zeros(0)
    st = res.stats
    return dict(
        scans=int(len(ts)), nodes=int(st["nodes"]), laser=laser_summary(log),
        hypotheses=int(st["hypotheses"]), scgp_rejected=int(st["rejected"]),
        closures_accepted=int(st["accepted"]), closures_switched_off=int(st["switched_off"]),
        kernel=opt.kernel, dcs_phi=opt.dcs_phi, switch_off_scale=opt.switch_off_scale,
        sequential_chi2=dict(median=float(np.median(chi_seq)) if chi_seq.size else None,
                             max=float(chi_seq.max()) if chi_seq.size else None),
        odometry=dict(res.odometry, warning=odometry_warning(res)),
        odometry_model=asdict(res.odometry_model) if res.odometry_model is not None else None,
        incremental_window=dict(mean=st.get("inc_window_mean"), max=st.get("inc_window_max"),
                                fused=int(st.get("inc_fused", 0)),
                                odometry_untrusted=int(st.get("inc_untrusted", 0)),
                                sigmas=opt.odo_window_sigmas, floor=list(opt.inc_window),
                                cap=list(opt.inc_window_max)),
        closures=closures, edges_columns=["node_i", "node_j", "loop", "chi2", "scale"], edges=edges)

"""Graph SLAM for 2-D laser logs: scan-matching front end, SCGP-verified loop closures, LM back end.

Pipeline (Olson 2009 for the front end and the loop-closure verification, Grisetti et al. 2010 for the
graph):

1. **Incremental matching.** Every scan is matched (correlative search + refinement,
   :mod:`dyngrid.slam.scanmatch`) against a local map built from the last ``local_keyframes`` keyframes,
   starting from the previous pose compounded with the odometry increment.
2. **Keyframes.** A scan becomes a node when the laser has moved ``keyframe_dist`` [m] or turned
   ``keyframe_angle`` [rad] since the last node; consecutive nodes are joined by their matched relative pose.
3. **Loop-closure hypotheses.** For each new node, older nodes that may be within sensor range given the
   dead-reckoning uncertainty (distance below ``loop_radius`` + growth with the path travelled between them)
   are matched against the current local map with a window that grows with that path length; matches
   scoring at least ``loop_min_score`` become hypotheses.
4. **SCGP.** Hypotheses are pooled; when the pool is large enough (or no new hypothesis arrived for a while)
   the pool is verified by single-cluster spectral partitioning (:mod:`dyngrid.slam.scgp`); accepted ones
   become robust (Cauchy) edges and the whole graph is optimised (:mod:`dyngrid.slam.optimize`).
5. **Output.** Every scan's pose is its node's optimised pose compounded with the scan's matched offset from
   that node; optionally each scan is re-matched against the final map (``final_refine``).

All poses inside are *laser* poses; :func:`graph_slam` returns robot poses (laser offset removed).
"""

from __future__ import annotations

import time
from dataclasses import asdict, dataclass, field

import numpy as np

from dyngrid.errors import InputError
from dyngrid.geometry import inverse, oplus, ominus, transform_points
from dyngrid.slam.optimize import optimize_pose_graph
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
    inc_window: tuple = (0.25, 0.25, 0.2)
    inc_min_score: float = 0.25       # below: keep the odometry guess
    loop_radius: float = 3.0
    loop_radius_growth: float = 0.02  # extra radius per metre travelled between the two nodes
    loop_min_travel: float = 8.0      # only nodes at least this far back along the path
    loop_window: tuple = (0.6, 0.6, 0.25)
    loop_window_growth: tuple = (0.01, 0.01, 0.002)  # per metre travelled, capped by loop_window_max
    loop_window_max: tuple = (2.0, 2.0, 0.6)
    loop_min_score: float = 0.55
    loop_per_node: int = 4            # hypotheses attempted per new node (nearest visits first)
    loop_neighbors: int = 2           # query = the old node's scan and ±this many neighbour scans
    loop_max_points: int = 200        # query points kept (evenly subsampled) for a loop-closure match
    pool_size: int = 12
    pool_idle: int = 6                # run SCGP when no hypothesis arrived for this many nodes
    scgp_ratio: float = 2.0
    scgp_min_size: int = 2
    noise: TrajectoryNoise = field(default_factory=lambda: TrajectoryNoise(0.01, 0.001, 0.01, 0.002))
    seq_sigma: tuple = (0.02, 0.02, 0.01)  # σ of consecutive-node edges
    loop_sigma_floor: tuple = (0.05, 0.05, 0.02)
    final_refine: bool = True
    final_window: tuple = (0.1, 0.1, 0.05)

    def as_dict(self) -> dict:
        d = asdict(self)
        d["noise"] = asdict(self.noise)
        return d


@dataclass
class GraphSlamResult:
    """poses : (N, 3) robot poses of every scan; node_scan : (K,) scan index of each node;
    node_poses : (K, 3) laser poses of the nodes; edges : (E, 2) node pairs; loop : (E,) bool;
    stats : counts (hypotheses, accepted, rejected, SCGP runs) and timings [s]."""

    poses: np.ndarray
    node_scan: np.ndarray
    node_poses: np.ndarray
    edges: np.ndarray
    loop: np.ndarray
    stats: dict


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
    P = odo[0].copy()
    pool = []  # (a, b, z, cov)
    anchor_len = 0.0  # path length at the newest node of an accepted loop closure
    idle = 0
    st = dict(hypotheses=0, attempted=0, accepted=0, rejected=0, ambiguous_sets=0, scgp_runs=0,
              inc_failures=0, optimizations=0)
    t_match = t_loop = t_opt = 0.0
    seq_cov = np.diag(np.square(opt.seq_sigma))
    floor_cov = np.diag(np.square(opt.loop_sigma_floor))

    def optimise(final=False):
        nonlocal nodes, t_opt
        t0 = time.perf_counter()
        i, j, z, info, loop = graph.arrays()
        if len(i) == 0:
            return
        res = optimize_pose_graph(np.array(nodes), i, j, z, info, robust=loop, max_iter=50 if final else 20)
        nodes = [p for p in res.poses]
        st["optimizations"] += 1
        t_opt += time.perf_counter() - t0

    def run_scgp():
        nonlocal pool, anchor_len
        a = np.array([h[0] for h in pool])
        b = np.array([h[1] for h in pool])
        z = np.array([h[2] for h in pool])
        cov = np.array([h[3] for h in pool])
        A = consistency_matrix(a, b, z, cov, np.array(nodes), np.array(length), np.array(turn), opt.noise)
        res = scgp(A, ratio=opt.scgp_ratio, min_size=opt.scgp_min_size)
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
        guess = oplus(P, ominus(odo[k - 1], odo[k]))
        pts = pts_scan[k]
        if not opt.incremental:
            P = guess
        elif len(pts) >= 10:
            m = match(table, pts, guess, window=opt.inc_window)
            if m.score >= opt.inc_min_score:
                P = m.pose
            else:
                P = guess
                st["inc_failures"] += 1
        else:
            P = guess
            st["inc_failures"] += 1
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
        graph.add(cur - 1, cur, d, seq_cov, loop=False)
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
                if mm.score < opt.loop_min_score:
                    continue
                zq = ominus(mm.pose, P)  # node cur seen from node q
                cov = _rotate_cov(mm.covariance, -mm.pose[2]) + floor_cov
                pool.append((q, cur, zq, cov))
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
    optimise(final=True)
    X = np.array(nodes)
    laser = oplus(X[scan_node], scan_rel)
    t_refine = 0.0
    if opt.final_refine:
        t0 = time.perf_counter()
        world = np.vstack([transform_points(X[q], node_pts[q]) for q in range(len(nodes)) if len(node_pts[q])])
        big = LookupTable.from_points(world, resolution=opt.resolution, sigma=opt.sigma, margin=1.0)
        for k in range(n):
            if len(pts_scan[k]) >= 10:
                m = match(big, pts_scan[k], laser[k], window=opt.final_window)
                if m.score >= opt.inc_min_score:
                    laser[k] = m.pose
        t_refine = time.perf_counter() - t0
    robot = oplus(laser, inverse(offset)[None, :])
    i, j, _, _, loop = graph.arrays()
    st.update(nodes=len(nodes), edges=int(len(i)), loop_edges=int(loop.sum()),
              t_match=t_match, t_loop=t_loop, t_optimize=t_opt, t_refine=t_refine,
              t_total=time.perf_counter() - t_start)
    return GraphSlamResult(poses=robot, node_scan=np.array(node_scan), node_poses=X,
                           edges=np.column_stack([i, j]) if len(i) else np.zeros((0, 2), int),
                           loop=loop, stats=st)

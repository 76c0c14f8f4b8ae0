"""Correlative scan matching (Olson 2009) with Gauss–Newton refinement on a smooth likelihood field.

A *lookup table* rasterises the reference (a scan's points or a grid map's occupied cells) into a field
``L(c) = exp(−d(c)²/(2σ²))`` with ``d`` the distance [m] from the centre of cell ``c`` to the nearest reference
point (Olson 2009, §III-A; Thrun et al., *Probabilistic Robotics*, likelihood field, Table 6.3).  The score of
a pose ``T`` for the query points ``p_k`` is ``S(T) = (1/n) Σ_k L(cell(T p_k))`` ∈ [0, 1].

Search (Olson 2009, §IV): the window ``(±wx, ±wy, ±wθ)`` is searched exhaustively.  A low-resolution table
``L_k(c) = max_{0≤a,b<k} L(c + (a, b))`` upper-bounds the score of every fine translation inside a k×k block, so
coarse candidates are visited best first and a block is only refined while its bound beats the best fine score
found so far (branch and bound: the result is the exact maximiser over the fine grid).  The covariance comes
from the response around the maximum (Olson 2009, Eq. 15–17): with weights ``w ∝ exp((S − S_max)/τ)`` over the
evaluated poses, ``Σ = K/s − u uᵀ/s²`` with ``K = Σ w x xᵀ``, ``u = Σ w x``, ``s = Σ w``; it is floored at the
discretisation variance.  The maximiser is refined by Gauss–Newton on ``Σ_k (1 − L̃(T p_k))²`` with ``L̃`` the
bilinear interpolation of the field (as Hector SLAM / Cartographer's Ceres matcher do).

References
----------
E. Olson, "Real-time correlative scan matching", ICRA 2009.
S. Kohlbrecher et al., "A flexible and scalable SLAM system with full 3D motion estimation", SSRR 2011.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numba import njit

from dyngrid.config import NJIT
from dyngrid.errors import InputError
from dyngrid.geometry import transform_points, wrap_angle


# ----------------------------------------------------------------------------------------------- kernels
@njit(**NJIT)
def _block_max(table: np.ndarray, k: int) -> np.ndarray:
    """``out[iy, ix] = max(table[iy:iy+k, ix:ix+k])`` (cells beyond the edge count as 0)."""
    h, w = table.shape
    tmp = np.zeros((h, w))
    for iy in range(h):
        for ix in range(w):
            m = 0.0
            for a in range(k):
                if ix + a < w and table[iy, ix + a] > m:
                    m = table[iy, ix + a]
            tmp[iy, ix] = m
    out = np.zeros((h, w))
    for iy in range(h):
        for ix in range(w):
            m = 0.0
            for b in range(k):
                if iy + b < h and tmp[iy + b, ix] > m:
                    m = tmp[iy + b, ix]
            out[iy, ix] = m
    return out


@njit(**NJIT)
def _base_cells(pts: np.ndarray, thetas: np.ndarray, x0: float, y0: float, ox: float, oy: float,
                res: float):
    """Cell indices ``(R, n)`` of the points rotated by each ``thetas[r]`` and shifted by ``(x0, y0)``."""
    R = thetas.shape[0]
    n = pts.shape[0]
    cx = np.empty((R, n), dtype=np.int64)
    cy = np.empty((R, n), dtype=np.int64)
    for r in range(R):
        c = np.cos(thetas[r])
        s = np.sin(thetas[r])
        for i in range(n):
            wx = x0 + c * pts[i, 0] - s * pts[i, 1]
            wy = y0 + s * pts[i, 0] + c * pts[i, 1]
            cx[r, i] = np.int64(np.floor((wx - ox) / res))
            cy[r, i] = np.int64(np.floor((wy - oy) / res))
    return cx, cy


@njit(**NJIT)
def _score_at(table: np.ndarray, cx: np.ndarray, cy: np.ndarray, r: int, dx: int, dy: int) -> float:
    """Sum of table values of the points of rotation ``r`` shifted by ``(dx, dy)`` cells."""
    h, w = table.shape
    tot = 0.0
    for i in range(cx.shape[1]):
        ix = cx[r, i] + dx
        iy = cy[r, i] + dy
        if 0 <= ix < w and 0 <= iy < h:
            tot += table[iy, ix]
    return tot


@njit(**NJIT)
def _coarse_scores(low: np.ndarray, cx: np.ndarray, cy: np.ndarray, A: int, k: int) -> np.ndarray:
    """Upper-bound scores ``(R, 2A+1, 2A+1)`` of coarse blocks starting at offsets ``(k·a, k·b)`` cells."""
    R = cx.shape[0]
    out = np.empty((R, 2 * A + 1, 2 * A + 1))
    for r in range(R):
        for a in range(2 * A + 1):
            for b in range(2 * A + 1):
                out[r, a, b] = _score_at(low, cx, cy, r, (a - A) * k, (b - A) * k)
    return out


@njit(**NJIT)
def _branch_and_bound(table: np.ndarray, cx: np.ndarray, cy: np.ndarray, coarse: np.ndarray,
                      A: int, k: int, lim: int):
    """Exact maximiser over fine offsets ``|dx|, |dy| ≤ lim`` cells, visiting coarse blocks best first.

    Returns ``(best_r, best_dx, best_dy, best_score, n_blocks_refined)``.
    """
    na = coarse.shape[1]
    flat = coarse.ravel()
    order = np.argsort(-flat)
    best = -1.0
    br, bdx, bdy = 0, 0, 0
    nref = 0
    for q in range(order.shape[0]):
        idx = order[q]
        if flat[idx] <= best:
            break
        r = idx // (na * na)
        a = (idx // na) % na
        b = idx % na
        nref += 1
        for u in range(k):
            dx = (a - A) * k + u
            if dx < -lim or dx > lim:
                continue
            for v in range(k):
                dy = (b - A) * k + v
                if dy < -lim or dy > lim:
                    continue
                s = _score_at(table, cx, cy, r, dx, dy)
                if s > best:
                    best = s
                    br, bdx, bdy = r, dx, dy
    return br, bdx, bdy, best, nref


@njit(**NJIT)
def _local_response(table: np.ndarray, cx: np.ndarray, cy: np.ndarray, r0: int, dx0: int, dy0: int,
                    nr: int, nt: int) -> np.ndarray:
    """Fine scores on the ``(2nr+1, 2nt+1, 2nt+1)`` neighbourhood of ``(r0, dx0, dy0)``; −1 outside."""
    R = cx.shape[0]
    out = np.full((2 * nr + 1, 2 * nt + 1, 2 * nt + 1), -1.0)
    for i in range(2 * nr + 1):
        r = r0 + i - nr
        if r < 0 or r >= R:
            continue
        for a in range(2 * nt + 1):
            for b in range(2 * nt + 1):
                out[i, a, b] = _score_at(table, cx, cy, r, dx0 + a - nt, dy0 + b - nt)
    return out


@njit(**NJIT)
def _bilinear(field: np.ndarray, ox: float, oy: float, res: float, x: float, y: float):
    """Bilinear interpolation of cell-centred ``field`` at ``(x, y)`` [m]; returns (value, d/dx, d/dy)."""
    h, w = field.shape
    u = (x - ox) / res - 0.5
    v = (y - oy) / res - 0.5
    i0 = int(np.floor(u))
    j0 = int(np.floor(v))
    if i0 < 0 or j0 < 0 or i0 + 1 >= w or j0 + 1 >= h:
        return 0.0, 0.0, 0.0
    fx = u - i0
    fy = v - j0
    f00 = field[j0, i0]
    f10 = field[j0, i0 + 1]
    f01 = field[j0 + 1, i0]
    f11 = field[j0 + 1, i0 + 1]
    val = (f00 * (1 - fx) + f10 * fx) * (1 - fy) + (f01 * (1 - fx) + f11 * fx) * fy
    gx = ((f10 - f00) * (1 - fy) + (f11 - f01) * fy) / res
    gy = ((f01 - f00) * (1 - fx) + (f11 - f10) * fx) / res
    return val, gx, gy


@njit(**NJIT)
def _field_cost(field, ox, oy, res, pts, x, y, th):
    c = np.cos(th)
    s = np.sin(th)
    cost = 0.0
    for i in range(pts.shape[0]):
        val, gx, gy = _bilinear(field, ox, oy, res, x + c * pts[i, 0] - s * pts[i, 1],
                                y + s * pts[i, 0] + c * pts[i, 1])
        cost += (1.0 - val) ** 2
    return cost


@njit(**NJIT)
def _gauss_newton(field: np.ndarray, ox: float, oy: float, res: float, pts: np.ndarray,
                  pose0: np.ndarray, iters: int, max_step: float) -> np.ndarray:
    """Levenberg–Marquardt on ``Σ (1 − L̃(T p))²``; returns ``[x, y, θ, cost, n_iter]``."""
    x, y, th = pose0[0], pose0[1], pose0[2]
    cost = _field_cost(field, ox, oy, res, pts, x, y, th)
    lam = 1e-3
    it = 0
    for it in range(iters):
        c = np.cos(th)
        s = np.sin(th)
        H = np.zeros((3, 3))
        g = np.zeros(3)
        for i in range(pts.shape[0]):
            px, py = pts[i, 0], pts[i, 1]
            wx = x + c * px - s * py
            wy = y + s * px + c * py
            val, gx, gy = _bilinear(field, ox, oy, res, wx, wy)
            rsd = 1.0 - val
            # d(rsd)/d(x, y, th) = −∇L · [I | dR/dθ p]
            j0 = -gx
            j1 = -gy
            j2 = -(gx * (-s * px - c * py) + gy * (c * px - s * py))
            J = (j0, j1, j2)
            for a in range(3):
                g[a] += J[a] * rsd
                for b in range(3):
                    H[a, b] += J[a] * J[b]
        accepted = False
        rel = 0.0
        for _ in range(6):
            Hd = H.copy()
            for a in range(3):
                Hd[a, a] += lam * (H[a, a] + 1e-9)
            step = -np.linalg.solve(Hd, g)
            nt = np.sqrt(step[0] ** 2 + step[1] ** 2)
            if nt > max_step:
                step *= max_step / nt
            nc = _field_cost(field, ox, oy, res, pts, x + step[0], y + step[1], th + step[2])
            if nc < cost:
                rel = (cost - nc) / (cost + 1e-12)
                x += step[0]
                y += step[1]
                th += step[2]
                cost = nc
                lam = max(lam * 0.3, 1e-7)
                accepted = True
                break
            lam *= 10.0
        if not accepted or rel < 1e-9:
            break
    return np.array([x, y, th, cost, float(it + 1)])


# ------------------------------------------------------------------------------------------ Python fronts
def scan_points(ranges, angles, max_range: float, min_range: float = 0.05,
                use_range: float | None = None) -> np.ndarray:
    """End points ``(n, 2)`` [m] in the laser frame of the valid beams (``min_range ≤ r < max_range``).

    ``use_range`` [m] additionally drops readings beyond it (far readings are noisy and slow the search).
    """
    r = np.asarray(ranges, dtype=np.float64)
    a = np.asarray(angles, dtype=np.float64)
    if r.shape != a.shape:
        raise InputError(f"{r.shape[0]} ranges but {a.shape[0]} beam angles", field="ranges")
    lim = max_range if use_range is None else min(max_range, use_range)
    ok = np.isfinite(r) & (r >= min_range) & (r < lim) & (r < max_range)
    return np.column_stack([r[ok] * np.cos(a[ok]), r[ok] * np.sin(a[ok])])


@dataclass(frozen=True)
class LookupTable:
    """Likelihood field ``L`` (H, W) on a grid and its k×k block maximum for the coarse search.

    ``origin`` is the world position [m] of the lower-left corner of cell (0, 0); row 0 is the bottom row, as
    in :class:`dyngrid.grid.gridmap.GridMap`.
    """

    field: np.ndarray
    low: np.ndarray
    resolution: float
    origin: tuple
    block: int
    sigma: float

    @staticmethod
    def _from_mask(mask: np.ndarray, resolution: float, origin, sigma: float, block: int,
                   px: np.ndarray | None = None, py: np.ndarray | None = None) -> "LookupTable":
        """Field from the marked cells; ``px, py`` (H, W) are the mean point positions [m] in marked cells.

        The distance of a cell centre is measured to the *point* stored in its nearest marked cell (exact
        Euclidean transform for the cell, sub-cell accurate for the point), so the field keeps the points'
        precision instead of snapping them to cell centres.
        """
        from scipy.ndimage import distance_transform_edt

        if not mask.any():
            raise InputError("the reference has no points to match against", field="reference")
        _, (ny, nx) = distance_transform_edt(~mask, return_indices=True)
        h, w = mask.shape
        cxw = origin[0] + (np.arange(w)[None, :] + 0.5) * resolution
        cyw = origin[1] + (np.arange(h)[:, None] + 0.5) * resolution
        if px is None:
            qx = origin[0] + (nx + 0.5) * resolution
            qy = origin[1] + (ny + 0.5) * resolution
        else:
            qx = px[ny, nx]
            qy = py[ny, nx]
        d2 = (cxw - qx) ** 2 + (cyw - qy) ** 2
        field = np.exp(-0.5 * d2 / sigma ** 2)
        return LookupTable(field=field, low=_block_max(field, int(block)), resolution=float(resolution),
                           origin=(float(origin[0]), float(origin[1])), block=int(block), sigma=float(sigma))

    @classmethod
    def from_points(cls, points, resolution: float = 0.05, sigma: float = 0.05, margin: float = 2.0,
                    block: int = 8, connect: float = 0.0) -> "LookupTable":
        """Table over the bounding box of ``points`` (n, 2) [m] grown by ``margin`` [m].

        ``connect`` [m]: consecutive points closer than this are joined by a line (scan points in beam order
        sample a surface; rasterising the surface instead of the samples removes the bumps between them).
        """
        pts = np.asarray(points, dtype=np.float64).reshape(-1, 2)
        if pts.shape[0] == 0:
            raise InputError("the reference scan has no valid points", field="reference")
        if connect > 0 and pts.shape[0] > 1:
            seg = np.diff(pts, axis=0)
            ln = np.hypot(seg[:, 0], seg[:, 1])
            sel = np.nonzero((ln < connect) & (ln > 0.5 * resolution))[0]
            if sel.size:
                nsub = np.ceil(ln[sel] / (0.5 * resolution)).astype(np.int64)
                rep = np.repeat(sel, nsub)
                start = np.repeat(np.cumsum(nsub) - nsub, nsub)
                frac = (np.arange(rep.size) - start) / np.repeat(nsub, nsub)
                pts = np.vstack([pts, pts[rep] + frac[:, None] * seg[rep]])
        lo = np.floor((pts.min(axis=0) - margin) / resolution) * resolution
        hi = pts.max(axis=0) + margin
        w = int(np.ceil((hi[0] - lo[0]) / resolution)) + 1
        h = int(np.ceil((hi[1] - lo[1]) / resolution)) + 1
        ix = np.floor((pts[:, 0] - lo[0]) / resolution).astype(np.int64)
        iy = np.floor((pts[:, 1] - lo[1]) / resolution).astype(np.int64)
        flat = iy * w + ix
        cnt = np.bincount(flat, minlength=h * w).reshape(h, w)
        px = np.bincount(flat, weights=pts[:, 0], minlength=h * w).reshape(h, w)
        py = np.bincount(flat, weights=pts[:, 1], minlength=h * w).reshape(h, w)
        mask = cnt > 0
        px[mask] /= cnt[mask]
        py[mask] /= cnt[mask]
        return cls._from_mask(mask, resolution, lo, sigma, block, px, py)

    @classmethod
    def from_gridmap(cls, gridmap, sigma: float = 0.05, threshold: float | None = None,
                     block: int = 8) -> "LookupTable":
        """Table on the cells of ``gridmap`` (``dyngrid.grid.gridmap.GridMap``) from its occupied cells."""
        mask = gridmap.occupied_mask(threshold)
        return cls._from_mask(mask, gridmap.resolution, gridmap.origin[:2], sigma, block)

    def score(self, pose, points) -> float:
        """Mean table value ``S(T)`` ∈ [0, 1] of ``points`` (n, 2) under ``pose`` (nearest cell)."""
        pts = np.ascontiguousarray(points, dtype=np.float64).reshape(-1, 2)
        if pts.shape[0] == 0:
            return 0.0
        cx, cy = _base_cells(pts, np.array([float(pose[2])]), float(pose[0]), float(pose[1]),
                             self.origin[0], self.origin[1], self.resolution)
        return _score_at(self.field, cx, cy, 0, 0, 0) / pts.shape[0]


@dataclass(frozen=True)
class MatchResult:
    """Result of :func:`match`.

    pose : (3,) refined pose of the query frame in the table's frame ``(x [m], y [m], θ [rad])``.
    score : mean likelihood-field value of the query points at ``pose`` (bilinear), in [0, 1].
    grid_score : best score on the search grid (nearest cell).
    covariance : (3, 3) from the response around the maximum [m², m·rad, rad²].
    n_points : number of query points.
    n_blocks : coarse blocks refined by branch and bound (of ``n_coarse``).
    """

    pose: np.ndarray
    score: float
    grid_score: float
    covariance: np.ndarray
    n_points: int
    n_blocks: int
    n_coarse: int


def local_map_table(poses, points, resolution: float, sigma: float) -> LookupTable | None:
    """Lookup table of a local map: the scans ``points`` (sensor frame) placed at their ``poses`` (laser
    poses), neighbouring end points joined (``connect`` 0.3 m); ``None`` when no scan has points.  The local
    map both graph SLAM's front end and the RBPF's scan odometry match a new scan against."""
    world = [transform_points(q, pp) for q, pp in zip(poses, points) if len(pp)]
    if not world:
        return None
    return LookupTable.from_points(np.vstack(world), resolution=resolution, sigma=sigma, margin=1.0, connect=0.3)


def match(table: LookupTable, points, guess, window=(0.3, 0.3, np.radians(15.0)),
          angle_step: float | None = None, refine: bool = True, temperature: float = 0.02,
          response_cells: int = 3) -> MatchResult:
    """Match query ``points`` (n, 2) [m] (sensor frame) against ``table`` around ``guess`` (x, y, θ).

    Parameters
    ----------
    window : (wx [m], wy [m], wθ [rad])
        Half-widths of the search window around ``guess``.
    angle_step : float, optional
        Rotation step [rad]; default ``resolution / r90`` (the 90th-percentile point range moves about one
        cell per step, Olson 2009 §IV-C), clipped to [0.1°, 1°].
    refine : bool
        Gauss–Newton refinement on the bilinear field after the grid search.
    temperature : float
        ``τ`` of the response weights ``exp((S − S_max)/τ)`` for the covariance (S is the mean score).
    """
    pts = np.ascontiguousarray(points, dtype=np.float64).reshape(-1, 2)
    n = pts.shape[0]
    if n < 3:
        raise InputError(f"need at least 3 valid points to match, got {n}", field="points")
    guess = np.asarray(guess, dtype=np.float64)
    res = table.resolution
    k = table.block
    if angle_step is None:
        r90 = float(np.percentile(np.hypot(pts[:, 0], pts[:, 1]), 90))
        angle_step = float(np.clip(res / max(r90, 1e-3), np.radians(0.1), np.radians(1.0)))
    J = int(np.ceil(window[2] / angle_step))
    thetas = guess[2] + angle_step * np.arange(-J, J + 1)
    lim = int(np.ceil(max(window[0], window[1]) / res))
    A = int(np.ceil((lim + 1) / k))
    ox, oy = table.origin
    cx, cy = _base_cells(pts, thetas, guess[0], guess[1], ox, oy, res)
    coarse = _coarse_scores(table.low, cx, cy, A, k)
    r, dx, dy, best, nref = _branch_and_bound(table.field, cx, cy, coarse, A, k, lim)
    # Covariance from the response in the neighbourhood of the maximum (Olson 2009, Eq. 15-17).
    nr = response_cells
    resp = _local_response(table.field, cx, cy, r, dx, dy, nr, response_cells)
    ii, aa, bb = np.nonzero(resp >= 0)
    s = resp[ii, aa, bb] / n
    w = np.exp((s - s.max()) / temperature)
    X = np.column_stack([(aa - response_cells) * res, (bb - response_cells) * res, (ii - nr) * angle_step])
    sw = w.sum()
    u = (w[:, None] * X).sum(axis=0)
    K = (w[:, None, None] * X[:, :, None] * X[:, None, :]).sum(axis=0)
    cov = K / sw - np.outer(u, u) / sw ** 2
    cov += np.diag([res ** 2 / 12.0, res ** 2 / 12.0, angle_step ** 2 / 12.0])
    pose = np.array([guess[0] + dx * res, guess[1] + dy * res, thetas[r]])
    score = best / n
    if refine:
        # Grid cells are indexed by floor, so the nearest-cell optimum is offset by up to one cell; the
        # smooth field starts GN from the grid maximiser and may move at most 2 cells.
        out = _gauss_newton(table.field, ox, oy, res, pts, pose, 30, 2.0 * res)
        cand = out[:3]
        if np.hypot(*(cand[:2] - pose[:2])) <= 3 * res and abs(cand[2] - pose[2]) <= 3 * angle_step:
            pose = cand
        score = _mean_field(table, pose, pts)
    pose[2] = wrap_angle(pose[2])
    return MatchResult(pose=pose, score=float(score), grid_score=float(best / n), covariance=cov,
                       n_points=n, n_blocks=int(nref), n_coarse=int(coarse.size))


def _mean_field(table: LookupTable, pose, pts) -> float:
    c, s = np.cos(pose[2]), np.sin(pose[2])
    x = pose[0] + c * pts[:, 0] - s * pts[:, 1]
    y = pose[1] + s * pts[:, 0] + c * pts[:, 1]
    u = (x - table.origin[0]) / table.resolution - 0.5
    v = (y - table.origin[1]) / table.resolution - 0.5
    i0 = np.floor(u).astype(np.int64)
    j0 = np.floor(v).astype(np.int64)
    h, w = table.field.shape
    ok = (i0 >= 0) & (j0 >= 0) & (i0 + 1 < w) & (j0 + 1 < h)
    fx, fy = u - i0, v - j0
    i0c, j0c = np.clip(i0, 0, w - 2), np.clip(j0, 0, h - 2)
    f = table.field
    val = ((f[j0c, i0c] * (1 - fx) + f[j0c, i0c + 1] * fx) * (1 - fy)
           + (f[j0c + 1, i0c] * (1 - fx) + f[j0c + 1, i0c + 1] * fx) * fy)
    return float(np.where(ok, val, 0.0).mean())


def match_scans(ref_points, query_points, guess, *, resolution: float = 0.03, sigma: float = 0.05,
                connect: float = 0.5, **kw) -> MatchResult:
    """Scan-to-scan: pose of the query scan's frame in the reference scan's frame (both (n, 2) [m]).

    The reference points must be in beam order when ``connect`` > 0 (see :meth:`LookupTable.from_points`).
    """
    w = kw.get("window", (0.3, 0.3, np.radians(15.0)))
    table = LookupTable.from_points(ref_points, resolution=resolution, sigma=sigma,
                                    margin=max(w[0], w[1]) + 1.0, connect=connect)
    return match(table, query_points, guess, **kw)


def match_to_map(gridmap, query_points, guess, *, sigma: float = 0.05, **kw) -> MatchResult:
    """Scan-to-map: world pose of the query scan's frame on ``gridmap`` (occupied cells as reference)."""
    return match(LookupTable.from_gridmap(gridmap, sigma=sigma), query_points, guess, **kw)

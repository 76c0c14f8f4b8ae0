"""Sparse nonlinear least squares over a 2-D pose graph (Levenberg–Marquardt on scipy.sparse).

Minimises ``F(x) = Σ_e ρ(e_ijᵀ Ω_ij e_ij)`` with the SE(2) edge error of g2o / Grisetti et al. (2010),
``e_ij = t2v(Z_ij⁻¹ · X_i⁻¹ · X_j)``, i.e. ``e_t = R_zᵀ(R_iᵀ(t_j − t_i) − t_z)``, ``e_θ = θ_j − θ_i − θ_z``
(wrapped).  Each iteration linearises, assembles the sparse normal equations ``(H + λ diag H) Δ = −b``
(Grisetti et al. 2010, Alg. 1) with one 3×3 block per node pair, and solves them with a sparse LU
(SuperLU via ``scipy.sparse.linalg.splu``).  Robust edges use iteratively reweighted least squares with one
of two kernels on ``s = e_ijᵀ Ω_ij e_ij``:

* ``cauchy``: ``ρ(s) = c² log(1 + s/c²)``, weight ``1/(1 + s/c²)``;
* ``dcs`` (dynamic covariance scaling, Agarwal et al. 2013, the closed form of Sünderhauf & Protzel's
  switchable constraints): the edge's information is scaled by ``w = σ²`` with
  ``σ = min(1, 2Φ/(Φ + s))``, ``ρ(s) = w·s``.  ``ρ`` redescends: an edge far from the rest of the graph
  (``s ≫ Φ``) keeps almost no weight, so a wrong loop closure is switched off instead of bending the map.
  ``σ`` is returned per edge (``OptimizeResult.scale``).  Since ``ρ`` redescends, DCS starts from the Cauchy
  solution (scale ``√Φ``) of the same graph; ``cost0`` is the DCS cost of that start.

Why our own solver: the graphs here are small (≤ a few thousand nodes) and SE(2) needs only the 3×3 edge
Jacobians, so 150 lines of numpy + scipy.sparse are faster to keep correct and dependency-free than binding
g2o/GTSAM/Ceres; ``scipy.optimize.least_squares`` handles sparse Jacobians but not angle wrapping on the
manifold, gauge fixing or IRLS per edge class.

References
----------
G. Grisetti, R. Kümmerle, C. Stachniss, W. Burgard, "A tutorial on graph-based SLAM", IEEE ITS Magazine
2(4), 2010.  R. Kümmerle et al., "g2o: a general framework for graph optimization", ICRA 2011.
N. Sünderhauf, P. Protzel, "Switchable constraints for robust pose graph SLAM", IROS 2012.
P. Agarwal, G. D. Tipaldi, L. Spinello, C. Stachniss, W. Burgard, "Robust map optimization using dynamic
covariance scaling", ICRA 2013.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp
from scipy.sparse.linalg import splu

from dyngrid.errors import InputError
from dyngrid.geometry import wrap_angle


@dataclass(frozen=True)
class OptimizeResult:
    poses: np.ndarray      # (N, 3) optimised poses
    cost0: float           # initial robust cost
    cost: float            # final robust cost
    iterations: int
    converged: bool
    scale: np.ndarray | None = None   # (E,) final weight factor σ of each edge (1 for non-robust edges)
    chi2: np.ndarray | None = None    # (E,) final e_ijᵀ Ω_ij e_ij of each edge


def edge_errors(poses, i, j, z) -> np.ndarray:
    """Edge errors ``e_ij`` (E, 3) of the poses (see module docstring)."""
    xi, xj = poses[i], poses[j]
    ci, si = np.cos(xi[:, 2]), np.sin(xi[:, 2])
    cz, sz = np.cos(z[:, 2]), np.sin(z[:, 2])
    dx, dy = xj[:, 0] - xi[:, 0], xj[:, 1] - xi[:, 1]
    lx = ci * dx + si * dy - z[:, 0]
    ly = -si * dx + ci * dy - z[:, 1]
    e = np.empty((len(i), 3))
    e[:, 0] = cz * lx + sz * ly
    e[:, 1] = -sz * lx + cz * ly
    e[:, 2] = wrap_angle(xj[:, 2] - xi[:, 2] - z[:, 2])
    return e


def _jacobians(poses, i, j, z):
    xi, xj = poses[i], poses[j]
    ci, si = np.cos(xi[:, 2]), np.sin(xi[:, 2])
    cz, sz = np.cos(z[:, 2]), np.sin(z[:, 2])
    dx, dy = xj[:, 0] - xi[:, 0], xj[:, 1] - xi[:, 1]
    E = len(i)
    # M = R_zᵀ R_iᵀ  (2×2 per edge)
    c, s = np.cos(xi[:, 2] + z[:, 2]), np.sin(xi[:, 2] + z[:, 2])
    M = np.empty((E, 2, 2))
    M[:, 0, 0], M[:, 0, 1], M[:, 1, 0], M[:, 1, 1] = c, s, -s, c
    # d(R_iᵀ d)/dθ_i = [[-s_i, c_i], [-c_i, -s_i]] d
    gx = -si * dx + ci * dy
    gy = -ci * dx - si * dy
    A = np.zeros((E, 3, 3))
    B = np.zeros((E, 3, 3))
    A[:, :2, :2] = -M
    A[:, 0, 2] = cz * gx + sz * gy
    A[:, 1, 2] = -sz * gx + cz * gy
    A[:, 2, 2] = -1.0
    B[:, :2, :2] = M
    B[:, 2, 2] = 1.0
    return A, B


KERNELS = ("cauchy", "dcs")


def dcs_scale(chi2, phi: float) -> np.ndarray:
    """Dynamic covariance scaling factor ``σ = min(1, 2Φ/(Φ + χ²))`` (Agarwal et al. 2013, Eq. 9)."""
    chi2 = np.asarray(chi2, dtype=np.float64)
    return np.minimum(1.0, 2.0 * phi / (phi + chi2))


def _robust_weights(chi2, robust, c2, kernel="cauchy"):
    w = np.ones_like(chi2)
    if robust is not None and np.any(robust):
        c = c2[robust]
        if kernel == "dcs":
            w[robust] = dcs_scale(chi2[robust], c) ** 2
        else:
            w[robust] = 1.0 / (1.0 + chi2[robust] / c)
    return w


def _cost(poses, i, j, z, info, robust, c2, kernel="cauchy"):
    e = edge_errors(poses, i, j, z)
    chi2 = np.einsum("ea,eab,eb->e", e, info, e)
    rho = chi2.copy()
    if robust is not None and np.any(robust):
        c = c2[robust]
        if kernel == "dcs":
            rho[robust] = dcs_scale(chi2[robust], c) ** 2 * chi2[robust]
        else:
            rho[robust] = c * np.log1p(chi2[robust] / c)
    return float(rho.sum()), e, chi2


def optimize_pose_graph(poses, i, j, z, info, *, fixed=(0,), robust=None, cauchy_c: float = 3.0,
                        max_iter: int = 30, tol: float = 1e-6, lam0: float = 1e-4, kernel: str = "cauchy",
                        dcs_phi: float = 1.0) -> OptimizeResult:
    """Levenberg–Marquardt over the pose graph.

    Parameters
    ----------
    poses : (N, 3) initial poses.
    i, j : (E,) node indices of each edge (``z`` is node ``j`` seen from node ``i``).
    z : (E, 3) measurements; info : (E, 3, 3) information matrices (inverse covariances).
    fixed : node indices held constant (gauge); default the first node.
    robust : (E,) bool, optional — edges with the robust kernel.
    kernel : ``"cauchy"`` (scale ``cauchy_c`` on sqrt(χ²)) or ``"dcs"`` (``Φ = dcs_phi`` on χ²); ``cauchy_c``
        and ``dcs_phi`` are one number or one per edge.
    tol : stop when the relative cost decrease falls below ``tol``.
    """
    x = np.array(poses, dtype=np.float64).reshape(-1, 3)
    i = np.asarray(i, dtype=np.int64)
    j = np.asarray(j, dtype=np.int64)
    z = np.asarray(z, dtype=np.float64).reshape(-1, 3)
    info = np.asarray(info, dtype=np.float64).reshape(-1, 3, 3)
    N, E = x.shape[0], len(i)
    if not (j.shape == (E,) and z.shape[0] == E and info.shape[0] == E):
        raise InputError("edge arrays disagree in length", field="edges")
    if E and (min(i.min(), j.min()) < 0 or max(i.max(), j.max()) >= N):
        raise InputError(f"edge node index outside 0..{N - 1}", field="edges")
    if robust is not None:
        robust = np.asarray(robust, dtype=bool)
    if kernel not in KERNELS:
        raise ValueError(f"kernel must be one of {', '.join(KERNELS)}, got {kernel!r}")
    dcs_phi = np.broadcast_to(np.asarray(dcs_phi, dtype=np.float64), (E,))
    cauchy_c = np.broadcast_to(np.asarray(cauchy_c, dtype=np.float64), (E,))
    if kernel == "dcs" and not np.all(dcs_phi > 0):
        raise ValueError("dcs_phi must be positive")
    if kernel == "dcs" and robust is not None and np.any(robust):
        # DCS redescends, so it needs a start inside the right basin: from a drifted start every loop closure
        # looks wrong.  The Cauchy kernel (same scale) brings the graph there first.
        warm = optimize_pose_graph(x, i, j, z, info, fixed=fixed, robust=robust, cauchy_c=np.sqrt(dcs_phi),
                                   max_iter=max_iter, tol=tol, lam0=lam0)
        x = warm.poses.copy()
    c2 = dcs_phi if kernel == "dcs" else cauchy_c ** 2
    free = np.ones(N, dtype=bool)
    free[list(fixed)] = False
    cost, e, chi2 = _cost(x, i, j, z, info, robust, c2, kernel)
    cost0 = cost
    lam = lam0
    converged = False
    it = 0
    # Block (row, col) patterns of the four 3×3 blocks of each edge.
    r3 = np.arange(3)
    for it in range(1, max_iter + 1):
        A, B = _jacobians(x, i, j, z)
        w = _robust_weights(chi2, robust, c2, kernel)
        W = info * w[:, None, None]
        We = np.einsum("eab,eb->ea", W, e)
        bi = np.einsum("eba,eb->ea", A, We)
        bj = np.einsum("eba,eb->ea", B, We)
        Hii = np.einsum("eba,ebc,ecd->ead", A, W, A)
        Hij = np.einsum("eba,ebc,ecd->ead", A, W, B)
        Hjj = np.einsum("eba,ebc,ecd->ead", B, W, B)
        rows = np.concatenate([(3 * i[:, None, None] + r3[None, :, None]).repeat(3, 2),
                               (3 * i[:, None, None] + r3[None, :, None]).repeat(3, 2),
                               (3 * j[:, None, None] + r3[None, :, None]).repeat(3, 2),
                               (3 * j[:, None, None] + r3[None, :, None]).repeat(3, 2)]).ravel()
        cols = np.concatenate([(3 * i[:, None, None] + r3[None, None, :]).repeat(3, 1),
                               (3 * j[:, None, None] + r3[None, None, :]).repeat(3, 1),
                               (3 * i[:, None, None] + r3[None, None, :]).repeat(3, 1),
                               (3 * j[:, None, None] + r3[None, None, :]).repeat(3, 1)]).ravel()
        data = np.concatenate([Hii, Hij, np.transpose(Hij, (0, 2, 1)), Hjj]).ravel()
        H = sp.coo_matrix((data, (rows, cols)), shape=(3 * N, 3 * N)).tocsr()
        b = np.zeros(3 * N)
        np.add.at(b, (3 * i[:, None] + r3[None, :]).ravel(), bi.ravel())
        np.add.at(b, (3 * j[:, None] + r3[None, :]).ravel(), bj.ravel())
        keep = np.repeat(free, 3)
        Hf = H[keep][:, keep].tocsc()
        bf = b[keep]
        dH = Hf.diagonal()
        accepted = False
        for _ in range(8):
            Hd = (Hf + sp.diags(lam * (dH + 1e-9))).tocsc()
            try:
                delta = -splu(Hd).solve(bf)
            except RuntimeError:  # singular (disconnected node): damp harder
                lam *= 10.0
                continue
            xn = x.copy()
            xn[free] += delta.reshape(-1, 3)
            xn[:, 2] = wrap_angle(xn[:, 2])
            nc, ne, nchi2 = _cost(xn, i, j, z, info, robust, c2, kernel)
            if nc <= cost:
                rel = (cost - nc) / max(cost, 1e-300)
                x, cost, e, chi2 = xn, nc, ne, nchi2
                lam = max(lam / 3.0, 1e-9)
                accepted = True
                break
            lam *= 10.0
        if not accepted or rel < tol:
            converged = True
            break
    scale = np.ones(E)
    if robust is not None and np.any(robust):
        scale[robust] = (dcs_scale(chi2[robust], c2[robust]) if kernel == "dcs"
                         else 1.0 / np.sqrt(1.0 + chi2[robust] / c2[robust]))
    return OptimizeResult(poses=x, cost0=cost0, cost=cost, iterations=it, converged=converged, scale=scale,
                          chi2=chi2)

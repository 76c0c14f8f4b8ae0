"""Single-cluster graph partitioning (SCGP) of loop-closure hypotheses (Olson 2005, 2009).

Each hypothesis ``k`` claims that node ``b_k`` sits at ``z_k`` (pose of ``b_k`` in the frame of ``a_k``, with
covariance ``Σ_k``).  Two hypotheses ``i`` and ``j`` form a loop with the trajectory prior (Olson 2009, Fig. 2)::

    L_ij = z_i ⊕ (x_{b_i} ⊖ x_{b_j}) ⊕ z_j⁻¹ ⊕ (x_{a_j} ⊖ x_{a_i}),

which is the identity when both are true.  With ``Σ_L`` the first-order covariance of that composition
(hypothesis covariances plus trajectory covariances that grow with the path length between the ends), the
pairwise consistency is ``A_ij = exp(−L_ijᵀ Σ_L⁻¹ L_ij)`` (``A_ii = 1``).  The most self-consistent subset
maximises the average consistency ``uᵀAu / uᵀu`` over indicator vectors ``u`` (Olson 2009, Eq. 1); its
relaxation is the dominant eigenvector ``v₁`` of ``A``.  Discretisation: the hypotheses are ranked by
``v₁`` and the prefix with the largest ``uᵀAu / uᵀu`` is kept.  The set is accepted only when it is
unambiguous, ``λ₁/λ₂ ≥ ratio`` (Olson 2005 uses 2): a "picket fence" of two equally good but incompatible
explanations has ``λ₁ ≈ λ₂`` and is rejected as a whole.

References
----------
E. Olson, M. Walter, S. Teller, J. Leonard, "Single-cluster spectral graph partitioning for robotics
applications", RSS 2005.  E. Olson, "Recognizing places using spectral clustered local matches",
Robotics and Autonomous Systems 57(12), 2009.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numba import njit

from dyngrid.config import NJIT
from dyngrid.errors import InputError
from dyngrid.geometry import wrap_angle_scalar as _wrap


@njit(**NJIT)
def _compound(a, Sa, b, Sb):
    """``a ⊕ b`` and its first-order covariance ``Ja Sa Jaᵀ + Jb Sb Jbᵀ`` (Smith, Self & Cheeseman)."""
    c = np.cos(a[2])
    s = np.sin(a[2])
    out = np.empty(3)
    out[0] = a[0] + c * b[0] - s * b[1]
    out[1] = a[1] + s * b[0] + c * b[1]
    out[2] = a[2] + b[2]
    Ja = np.eye(3)
    Ja[0, 2] = -s * b[0] - c * b[1]
    Ja[1, 2] = c * b[0] - s * b[1]
    Jb = np.eye(3)
    Jb[0, 0] = c
    Jb[0, 1] = -s
    Jb[1, 0] = s
    Jb[1, 1] = c
    return out, Ja @ Sa @ Ja.T + Jb @ Sb @ Jb.T


@njit(**NJIT)
def _invert(a, Sa):
    """``a⁻¹`` and its first-order covariance."""
    c = np.cos(a[2])
    s = np.sin(a[2])
    out = np.empty(3)
    out[0] = -c * a[0] - s * a[1]
    out[1] = s * a[0] - c * a[1]
    out[2] = -a[2]
    J = np.zeros((3, 3))
    J[0, 0] = -c
    J[0, 1] = -s
    J[0, 2] = s * a[0] - c * a[1]
    J[1, 0] = s
    J[1, 1] = -c
    J[1, 2] = c * a[0] + s * a[1]
    J[2, 2] = -1.0
    return out, J @ Sa @ J.T


@njit(**NJIT)
def _relative(xi, xj):
    """``xi ⊖ xj``: pose ``xj`` in the frame of ``xi``."""
    c = np.cos(xi[2])
    s = np.sin(xi[2])
    dx = xj[0] - xi[0]
    dy = xj[1] - xi[1]
    out = np.empty(3)
    out[0] = c * dx + s * dy
    out[1] = -s * dx + c * dy
    out[2] = xj[2] - xi[2]
    return out


@njit(**NJIT)
def _traj_cov(length, turn, sig_t2, sig_r2, floor_t2, floor_r2):
    S = np.zeros((3, 3))
    S[0, 0] = floor_t2 + sig_t2 * length
    S[1, 1] = floor_t2 + sig_t2 * length
    S[2, 2] = floor_r2 + sig_r2 * length + sig_r2 * turn
    return S


@njit(**NJIT)
def _consistency_kernel(z: np.ndarray, cov: np.ndarray, xa: np.ndarray, xb: np.ndarray,
                        la: np.ndarray, lb: np.ndarray, ta: np.ndarray, tb: np.ndarray,
                        noise: np.ndarray) -> np.ndarray:
    """Pairwise consistency matrix ``A`` (M, M); see the module docstring.

    ``la, lb`` [m] and ``ta, tb`` [rad] are the cumulative path length and turning of the nodes ``a_k``,
    ``b_k``; ``noise = [σ_t² per m, σ_r² per m (and per rad turned), floor_t², floor_r²]``.
    """
    M = z.shape[0]
    A = np.eye(M)
    for i in range(M):
        for j in range(i + 1, M):
            Db = _relative(xb[i], xb[j])
            SDb = _traj_cov(abs(lb[j] - lb[i]), abs(tb[j] - tb[i]), noise[0], noise[1], noise[2], noise[3])
            Da = _relative(xa[j], xa[i])
            SDa = _traj_cov(abs(la[j] - la[i]), abs(ta[j] - ta[i]), noise[0], noise[1], noise[2], noise[3])
            p, Sp = _compound(z[i], cov[i], Db, SDb)
            zi, Szi = _invert(z[j], cov[j])
            p, Sp = _compound(p, Sp, zi, Szi)
            p, Sp = _compound(p, Sp, Da, SDa)
            p[2] = _wrap(p[2])
            chi2 = p @ np.linalg.solve(Sp, p)
            A[i, j] = np.exp(-chi2)
            A[j, i] = A[i, j]
    return A


@dataclass(frozen=True)
class TrajectoryNoise:
    """Conservative dead-reckoning model for the trajectory part of a loop.

    sigma_t2 : translational variance growth [m² per m travelled].
    sigma_r2 : rotational variance growth [rad² per m travelled and per rad turned].
    floor_t2, floor_r2 : variance added to every segment [m²], [rad²].
    """

    sigma_t2: float = 0.01
    sigma_r2: float = 0.002
    floor_t2: float = 0.01
    floor_r2: float = 0.003

    def as_array(self) -> np.ndarray:
        return np.array([self.sigma_t2, self.sigma_r2, self.floor_t2, self.floor_r2], dtype=np.float64)


def consistency_matrix(a, b, z, cov, poses, path_length, path_turn,
                       noise: TrajectoryNoise = TrajectoryNoise()) -> np.ndarray:
    """Pairwise consistency ``A`` (M, M) of hypotheses ``(a_k, b_k, z_k, Σ_k)``.

    Parameters
    ----------
    a, b : (M,) int
        Node indices of each hypothesis (``z_k`` is node ``b_k`` seen from node ``a_k``).
    z : (M, 3) float64
        Measured relative poses ``(x [m], y [m], θ [rad])``.
    cov : (M, 3, 3) float64
        Their covariances.
    poses : (N, 3) float64
        Current trajectory estimate (the prior the loops are closed through).
    path_length, path_turn : (N,) float64
        Cumulative distance travelled [m] and absolute turning [rad] at each node.
    """
    a = np.asarray(a, dtype=np.int64)
    b = np.asarray(b, dtype=np.int64)
    z = np.ascontiguousarray(z, dtype=np.float64).reshape(-1, 3)
    cov = np.ascontiguousarray(cov, dtype=np.float64).reshape(-1, 3, 3)
    poses = np.ascontiguousarray(poses, dtype=np.float64).reshape(-1, 3)
    M = z.shape[0]
    if not (a.shape == b.shape == (M,) and cov.shape[0] == M):
        raise InputError(f"hypothesis arrays disagree: a {a.shape}, b {b.shape}, z {z.shape}, "
                         f"cov {cov.shape}", field="hypotheses")
    n = poses.shape[0]
    if M and (min(a.min(), b.min()) < 0 or max(a.max(), b.max()) >= n):
        raise InputError(f"hypothesis node index outside 0..{n - 1}", field="hypotheses")
    pl = np.asarray(path_length, dtype=np.float64)
    pt = np.asarray(path_turn, dtype=np.float64)
    return _consistency_kernel(z, cov, poses[a], poses[b], pl[a], pl[b], pt[a], pt[b], noise.as_array())


@dataclass(frozen=True)
class SCGPResult:
    """accepted : (M,) bool; vector : dominant eigenvector (sign fixed, ≥ 0 for the accepted);
    lambda1, lambda2 : the two largest eigenvalues; ambiguous : True when λ₁/λ₂ < ratio (all rejected);
    consistency : average consistency uᵀAu/uᵀu of the selected set."""

    accepted: np.ndarray
    vector: np.ndarray
    lambda1: float
    lambda2: float
    ambiguous: bool
    consistency: float


def scgp(A, ratio: float = 2.0, min_size: int = 1) -> SCGPResult:
    """Select the dominant self-consistent cluster of a symmetric consistency matrix ``A`` (M, M)."""
    A = np.asarray(A, dtype=np.float64)
    M = A.shape[0]
    if A.ndim != 2 or A.shape[1] != M:
        raise InputError(f"consistency matrix must be square, got {A.shape}", field="A")
    if M == 0:
        return SCGPResult(np.zeros(0, bool), np.zeros(0), 0.0, 0.0, True, 0.0)
    w, V = np.linalg.eigh(0.5 * (A + A.T))
    l1 = float(w[-1])
    l2 = float(w[-2]) if M > 1 else 0.0
    v = V[:, -1]
    if v.sum() < 0:
        v = -v
    order = np.argsort(-v, kind="stable")
    As = A[np.ix_(order, order)]
    # uᵀAu over every prefix of the ranking: the diagonal of the 2-D cumulative sum.
    S = np.cumsum(np.cumsum(As, axis=0), axis=1)
    k = np.arange(1, M + 1)
    avg = np.diag(S) / k
    valid = v[order] > 0
    avg = np.where(valid, avg, -np.inf)
    best_k = int(np.argmax(avg)) + 1
    accepted = np.zeros(M, dtype=bool)
    ambiguous = bool(M > 1 and l1 < ratio * max(l2, 0.0))
    if not ambiguous and best_k >= min_size:
        accepted[order[:best_k]] = True
    return SCGPResult(accepted=accepted, vector=v, lambda1=l1, lambda2=l2, ambiguous=ambiguous,
                      consistency=float(avg[best_k - 1]))

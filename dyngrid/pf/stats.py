"""Pose statistics of a weighted particle set, and the convergence and success tests of Tipaldi et al. 2013.

* :func:`weighted_mean_pose` — weighted mean of x, y; heading by the circular mean
  ``atan2(Σ w sin θ, Σ w cos θ)``.
* :func:`weighted_covariance` — ``Σ w r rᵀ`` of the residuals ``r = (x − x̄, y − ȳ, wrap(θ − θ̄))`` with
  normalised weights (the biased, "population" estimator, as Nav2 AMCL's ``pf_cluster_stats``; it departs
  from AMCL in the heading variance, which AMCL takes as ``−2 ln R`` of the circular mean resultant: here it
  is the variance of the wrapped residuals, so the matrix stays positive semi-definite).
* :class:`ConvergenceMonitor` — the paper's test: det of the 2×2 translational covariance < 0.5 m² and the
  angular variance < 0.3 rad², held while the robot travels at least 0.2 m (travel measured on the
  *odometry*, i.e. path length of the raw odometry since the condition began to hold, so a jumping estimate
  cannot fake travel).
* :func:`pose_error` and :func:`is_success` — position error [m], |heading error| [rad], success when
  within 1 m and 0.5 rad.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numba import njit

from dyngrid.config import NJIT
from dyngrid.errors import InputError
from dyngrid.geometry import wrap_angle, wrap_angle_scalar


@njit(**NJIT)
def _mean_cov_kernel(poses: np.ndarray, w: np.ndarray, mean: np.ndarray, cov: np.ndarray) -> None:
    """Weighted mean (circular heading) and covariance (wrapped heading residuals); ``w`` normalised."""
    sx = 0.0
    sy = 0.0
    ss = 0.0
    sc = 0.0
    for i in range(poses.shape[0]):
        sx += w[i] * poses[i, 0]
        sy += w[i] * poses[i, 1]
        ss += w[i] * math.sin(poses[i, 2])
        sc += w[i] * math.cos(poses[i, 2])
    th = math.atan2(ss, sc)
    mean[0] = sx
    mean[1] = sy
    mean[2] = th
    for a in range(3):
        for b in range(3):
            cov[a, b] = 0.0
    for i in range(poses.shape[0]):
        r0 = poses[i, 0] - sx
        r1 = poses[i, 1] - sy
        d = poses[i, 2] - th
        r2 = wrap_angle_scalar(d)
        wi = w[i]
        cov[0, 0] += wi * r0 * r0
        cov[0, 1] += wi * r0 * r1
        cov[0, 2] += wi * r0 * r2
        cov[1, 1] += wi * r1 * r1
        cov[1, 2] += wi * r1 * r2
        cov[2, 2] += wi * r2 * r2
    cov[1, 0] = cov[0, 1]
    cov[2, 0] = cov[0, 2]
    cov[2, 1] = cov[1, 2]


def _check(poses, weights):
    p = np.ascontiguousarray(poses, dtype=np.float64)
    if p.ndim != 2 or p.shape[1] != 3 or p.shape[0] == 0:
        raise InputError(f"poses must have shape (N, 3) with N >= 1, got {p.shape}", field="poses")
    if weights is None:
        w = np.full(p.shape[0], 1.0 / p.shape[0])
    else:
        w = np.ascontiguousarray(weights, dtype=np.float64)
        if w.shape != (p.shape[0],):
            raise InputError(f"weights must have shape ({p.shape[0]},), got {w.shape}", field="weights")
        if not np.all(np.isfinite(w)) or np.any(w < 0) or w.sum() <= 0:
            raise InputError("weights must be finite, >= 0 and not all zero", field="weights")
        w = w / w.sum()
    return p, w


def weighted_mean_and_covariance(poses, weights=None) -> tuple[np.ndarray, np.ndarray]:
    """``(mean (3,), cov (3, 3))`` of a weighted pose set (see the module docstring); one pass in numba."""
    p, w = _check(poses, weights)
    mean = np.empty(3)
    cov = np.empty((3, 3))
    _mean_cov_kernel(p, w, mean, cov)
    return mean, cov


def weighted_mean_pose(poses, weights=None) -> np.ndarray:
    """Weighted mean pose ``(x [m], y [m], θ [rad])``; θ is the circular mean."""
    return weighted_mean_and_covariance(poses, weights)[0]


def weighted_covariance(poses, weights=None) -> np.ndarray:
    """Weighted 3×3 covariance [m², m·rad, rad²] with heading residuals wrapped to (−π, π]."""
    return weighted_mean_and_covariance(poses, weights)[1]


def pose_error(estimate, reference) -> tuple[np.ndarray, np.ndarray]:
    """Position error [m] and absolute heading error [rad] of ``(…, 3)`` poses."""
    e = np.asarray(estimate, dtype=float)
    r = np.asarray(reference, dtype=float)
    d = np.hypot(e[..., 0] - r[..., 0], e[..., 1] - r[..., 1])
    a = np.abs(wrap_angle(e[..., 2] - r[..., 2]))
    return d, a


def is_success(estimate, reference, max_error_m: float = 1.0, max_error_rad: float = 0.5):
    """The paper's success test: position error < 1 m and |heading error| < 0.5 rad."""
    d, a = pose_error(estimate, reference)
    return (d < max_error_m) & (a < max_error_rad)


@dataclass(frozen=True)
class ConvergenceCriteria:
    """Thresholds of the convergence test (Tipaldi et al. 2013, Sec. 6.2).

    Parameters
    ----------
    max_det_xy : float
        Upper bound on det of the 2×2 translational covariance [m⁴].
    max_var_theta : float
        Upper bound on the heading variance [rad²].
    min_travel_m : float
        The condition must hold while the *odometry* travels this far [m].
    """

    max_det_xy: float = 0.5
    max_var_theta: float = 0.3
    min_travel_m: float = 0.2


class ConvergenceMonitor:
    """Stateful convergence test: feed it every filter update; it latches once converged.

    ``converged_at`` is the time of the update at which the condition began to hold in the streak that
    lasted ``min_travel_m`` of odometry travel; ``confirmed_at`` the time at which that travel was reached.
    A single update that breaks the condition resets the streak.
    """

    def __init__(self, criteria: ConvergenceCriteria = ConvergenceCriteria()):
        self.criteria = criteria
        self.converged = False
        self.converged_at: float | None = None
        self.confirmed_at: float | None = None
        self._streak_start: float | None = None
        self._travel = 0.0
        self._last_odom: np.ndarray | None = None

    @staticmethod
    def condition(cov, criteria: ConvergenceCriteria = ConvergenceCriteria()) -> bool:
        cov = np.asarray(cov, dtype=float)
        det = cov[0, 0] * cov[1, 1] - cov[0, 1] * cov[1, 0]
        return bool(det < criteria.max_det_xy and cov[2, 2] < criteria.max_var_theta)

    def update(self, t: float, cov, odom) -> bool:
        """Record one filter update at time ``t`` [s] with covariance ``cov`` and odometry pose ``odom``."""
        odom = np.asarray(odom, dtype=float)
        step = 0.0 if self._last_odom is None else float(np.hypot(*(odom[:2] - self._last_odom[:2])))
        self._last_odom = odom.copy()
        if self.converged:
            return True
        if self.condition(cov, self.criteria):
            if self._streak_start is None:
                self._streak_start = float(t)
                self._travel = 0.0
            else:
                self._travel += step
            if self._travel >= self.criteria.min_travel_m:
                self.converged = True
                self.converged_at = self._streak_start
                self.confirmed_at = float(t)
        else:
            self._streak_start = None
            self._travel = 0.0
        return self.converged

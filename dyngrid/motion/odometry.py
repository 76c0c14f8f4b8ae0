"""The odometry motion model, *Probabilistic Robotics* (Thrun, Burgard & Fox 2005), Tables 5.5 and 5.6.

The relative motion between two odometry readings ``ū_{t-1} = (x̄, ȳ, θ̄)`` and ``ū_t = (x̄', ȳ', θ̄')`` is
decomposed into a first rotation, a translation and a second rotation (Table 5.6, lines 2–4)::

    δrot1  = atan2(ȳ' − ȳ, x̄' − x̄) − θ̄
    δtrans = sqrt((x̄ − x̄')² + (ȳ − ȳ')²)
    δrot2  = θ̄' − θ̄ − δrot1

and each part is perturbed by zero-mean Gaussian noise whose *variance* is (lines 5–7)::

    var_rot1  = α1·δrot1² + α2·δtrans²
    var_trans = α3·δtrans² + α4·(δrot1² + δrot2²)
    var_rot2  = α1·δrot2² + α2·δtrans²

Two departures from the book, both taken from Nav2 AMCL's ``DifferentialMotionModel``:

* below ``min_trans`` (default 0.01 m) of translation the heading of the translation is meaningless, so
  ``δrot1 = 0`` (pure rotation: all of it goes into δrot2);
* the rotations entering the *variances* are ``min(|δrot|, |π − δrot|)`` (both wrapped), so that driving
  backwards is not treated as a half turn with huge rotational noise.

The sampling kernel is pure: it takes standard-normal draws made by a :class:`numpy.random.Generator` in the
Python front, so the same generator state gives the same particles.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numba import njit

from dyngrid.config import NJIT
from dyngrid.errors import InputError, OptionError
from dyngrid.geometry import wrap_angle_scalar as _wrap


@dataclass(frozen=True)
class OdometryMotionConfig:
    """Noise parameters of the odometry motion model (*Probabilistic Robotics* Table 5.6).

    Parameters
    ----------
    alpha1 : float
        Rotation noise from rotation [rad²/rad²].
    alpha2 : float
        Rotation noise from translation [rad²/m²].
    alpha3 : float
        Translation noise from translation [m²/m²].
    alpha4 : float
        Translation noise from rotation [m²/rad²].
    min_trans : float
        Translations below this [m] count as pure rotation (δrot1 = 0), as in AMCL (0.01 m).
    outlier_fraction : float
        ε of the contaminated-Gaussian motion noise (Tukey's contaminated normal): each particle's step is
        drawn, with probability ε, with every standard deviation multiplied by ``outlier_scale``.  Real
        odometry fails in ways the Gaussian does not cover — wheels slip, a bump turns the robot, a driver
        reports |v| so that reversing reads as driving forward — and a filter whose Gaussian never proposes
        such a step cannot follow the robot through one: the scan likelihood can only choose among the poses
        the motion model proposes.  0 gives Table 5.6 unchanged.
    outlier_scale : float
        Standard-deviation multiplier of the outlier component (≥ 1).

    Defaults are Nav2 AMCL's ``alpha1..alpha4 = 0.2``; the contamination is off (``outlier_fraction = 0``).
    """

    alpha1: float = 0.2
    alpha2: float = 0.2
    alpha3: float = 0.2
    alpha4: float = 0.2
    min_trans: float = 0.01
    outlier_fraction: float = 0.0
    outlier_scale: float = 5.0

    def __post_init__(self):
        for name in ("alpha1", "alpha2", "alpha3", "alpha4", "min_trans"):
            v = getattr(self, name)
            if not (isinstance(v, (int, float)) and math.isfinite(v) and v >= 0.0):
                raise OptionError(f"motion model {name} must be a finite number >= 0, got {v!r}")
        if not (0.0 <= self.outlier_fraction <= 1.0):
            raise OptionError(f"motion outlier_fraction must lie in [0, 1], got {self.outlier_fraction!r}")
        if not (math.isfinite(self.outlier_scale) and self.outlier_scale >= 1.0):
            raise OptionError(f"motion outlier_scale must be >= 1, got {self.outlier_scale!r}")

    @property
    def alphas(self) -> np.ndarray:
        return np.array([self.alpha1, self.alpha2, self.alpha3, self.alpha4], dtype=np.float64)


# --------------------------------------------------------------------------------------------- kernels
@njit(**NJIT)
def _decompose(x0: float, y0: float, t0: float, x1: float, y1: float, t1: float,
               min_trans: float) -> tuple:
    """(δrot1, δtrans, δrot2) of Table 5.6 lines 2–4, with AMCL's pure-rotation case."""
    dx = x1 - x0
    dy = y1 - y0
    trans = math.sqrt(dx * dx + dy * dy)
    if trans < min_trans:
        rot1 = 0.0
    else:
        rot1 = _wrap(math.atan2(dy, dx) - t0)
    rot2 = _wrap(t1 - t0 - rot1)
    return rot1, trans, rot2


@njit(**NJIT)
def _noise_rot(rot: float) -> float:
    """AMCL's magnitude of a rotation for the noise terms: ``min(|δ|, |π − δ|)`` (backward driving)."""
    return min(abs(rot), abs(_wrap(rot - math.pi)))


@njit(**NJIT)
def _variances(rot1: float, trans: float, rot2: float, alphas: np.ndarray) -> tuple:
    """Variances of the three motion components (Table 5.6 lines 5–7, AMCL's backward-aware rotations)."""
    r1 = _noise_rot(rot1)
    r2 = _noise_rot(rot2)
    a1, a2, a3, a4 = alphas[0], alphas[1], alphas[2], alphas[3]
    v_rot1 = a1 * r1 * r1 + a2 * trans * trans
    v_trans = a3 * trans * trans + a4 * (r1 * r1 + r2 * r2)
    v_rot2 = a1 * r2 * r2 + a2 * trans * trans
    return v_rot1, v_trans, v_rot2


@njit(**NJIT)
def _sample_odometry_kernel(poses: np.ndarray, odom0: np.ndarray, odom1: np.ndarray,
                            alphas: np.ndarray, min_trans: float, normals: np.ndarray,
                            scales: np.ndarray, out: np.ndarray) -> None:
    """Table 5.6 for every particle: ``out[i] = sample(x_t | u_t, poses[i])``.

    ``normals`` (N, 3) are standard-normal draws and ``scales`` (N,) the particles' standard-deviation
    multipliers (1, or ``outlier_scale`` for the contaminated component); the perturbation of component k
    is ``scales[i]·sqrt(var_k)·normals[i, k]`` subtracted from the odometry's δ (as the book and AMCL do).
    ``out`` may be ``poses`` (in-place update).
    """
    rot1, trans, rot2 = _decompose(odom0[0], odom0[1], odom0[2], odom1[0], odom1[1], odom1[2], min_trans)
    v1, vt, v2 = _variances(rot1, trans, rot2, alphas)
    s1 = math.sqrt(v1)
    st = math.sqrt(vt)
    s2 = math.sqrt(v2)
    for i in range(poses.shape[0]):
        k = scales[i]
        r1 = rot1 - k * s1 * normals[i, 0]
        tr = trans - k * st * normals[i, 1]
        r2 = rot2 - k * s2 * normals[i, 2]
        th = poses[i, 2]
        out[i, 0] = poses[i, 0] + tr * math.cos(th + r1)
        out[i, 1] = poses[i, 1] + tr * math.sin(th + r1)
        out[i, 2] = _wrap(th + r1 + r2)


@njit(**NJIT)
def _normal_pdf(a: float, var: float) -> float:
    """Density of N(0, var) at ``a`` (Table 5.2 ``prob(a, b²)``); a point mass where var = 0."""
    if var <= 0.0:
        return math.inf if a == 0.0 else 0.0
    return math.exp(-0.5 * a * a / var) / math.sqrt(2.0 * math.pi * var)


@njit(**NJIT)
def _density_kernel(x_prev: np.ndarray, x_curr: np.ndarray, odom0: np.ndarray, odom1: np.ndarray,
                    alphas: np.ndarray, min_trans: float, out: np.ndarray) -> None:
    """Table 5.5 ``motion_model_odometry(x_t, u_t, x_{t-1})`` for rows of ``x_prev``/``x_curr``.

    As in the book the variances use the hypothesised motion (δ̂ from ``x_prev → x_curr``); the product is
    a density over (δrot1, δtrans, δrot2) [1/(rad²·m)].
    """
    rot1, trans, rot2 = _decompose(odom0[0], odom0[1], odom0[2], odom1[0], odom1[1], odom1[2], min_trans)
    for i in range(x_prev.shape[0]):
        h1, ht, h2 = _decompose(x_prev[i, 0], x_prev[i, 1], x_prev[i, 2],
                                x_curr[i, 0], x_curr[i, 1], x_curr[i, 2], min_trans)
        v1, vt, v2 = _variances(h1, ht, h2, alphas)
        p1 = _normal_pdf(_wrap(rot1 - h1), v1)
        p2 = _normal_pdf(trans - ht, vt)
        p3 = _normal_pdf(_wrap(rot2 - h2), v2)
        out[i] = p1 * p2 * p3


# ------------------------------------------------------------------------------------------- fronts
def _pose3(a, name: str) -> np.ndarray:
    a = np.asarray(a, dtype=np.float64)
    if a.shape != (3,) or not np.all(np.isfinite(a)):
        raise InputError(f"{name} must be a finite pose (x, y, theta), got {a!r}", field=name)
    return a


def _poses(a, name: str) -> np.ndarray:
    a = np.ascontiguousarray(a, dtype=np.float64)
    if a.ndim != 2 or a.shape[1] != 3:
        raise InputError(f"{name} must have shape (N, 3), got {a.shape}", field=name)
    return a


def decompose_odometry(odom_prev, odom_curr, min_trans: float = 0.01) -> tuple[float, float, float]:
    """``(δrot1 [rad], δtrans [m], δrot2 [rad])`` of the odometry step (Table 5.6 lines 2–4)."""
    o0 = _pose3(odom_prev, "odom_prev")
    o1 = _pose3(odom_curr, "odom_curr")
    return _decompose(o0[0], o0[1], o0[2], o1[0], o1[1], o1[2], float(min_trans))


def motion_variances(odom_prev, odom_curr, config: OdometryMotionConfig = OdometryMotionConfig()
                     ) -> tuple[float, float, float]:
    """Variances ``(var_rot1 [rad²], var_trans [m²], var_rot2 [rad²])`` used to sample this step."""
    r1, tr, r2 = decompose_odometry(odom_prev, odom_curr, config.min_trans)
    return _variances(r1, tr, r2, config.alphas)


def sample_motion_model_odometry(poses, odom_prev, odom_curr,
                                 config: OdometryMotionConfig = OdometryMotionConfig(),
                                 rng: np.random.Generator | None = None, *, normals=None,
                                 out=None) -> np.ndarray:
    """Sample new poses for all particles (*Probabilistic Robotics* Table 5.6).

    Parameters
    ----------
    poses : (N, 3) array
        Particle poses ``(x [m], y [m], theta [rad])`` at time t−1.
    odom_prev, odom_curr : (3,) array
        Odometry readings at t−1 and t (any fixed odometry frame).
    config : OdometryMotionConfig
        ``alpha1..alpha4``.
    rng : numpy.random.Generator
        Source of the ``(N, 3)`` standard-normal draws (ignored when ``normals`` is given).
    normals : (N, 3) array, optional
        Standard-normal draws to use instead of ``rng`` (makes the kernel testable draw by draw); the
        outlier draws of ``config.outlier_fraction`` > 0 still come from ``rng``.
    out : (N, 3) float64 array, optional
        Where to write (may be ``poses`` itself for an in-place update).

    Returns
    -------
    (N, 3) float64 array of sampled poses, headings wrapped to (−π, π].
    """
    p = _poses(poses, "poses")
    o0 = _pose3(odom_prev, "odom_prev")
    o1 = _pose3(odom_curr, "odom_curr")
    if normals is None:
        if rng is None:
            raise OptionError("sample_motion_model_odometry needs a numpy.random.Generator (rng=...)")
        normals = rng.standard_normal((p.shape[0], 3))
    else:
        normals = np.ascontiguousarray(normals, dtype=np.float64)
        if normals.shape != p.shape:
            raise InputError(f"normals must have shape {p.shape}, got {normals.shape}", field="normals")
    scales = np.ones(p.shape[0])
    if config.outlier_fraction > 0.0:
        if rng is None:
            raise OptionError("outlier_fraction > 0 needs a numpy.random.Generator (rng=...)")
        scales[rng.random(p.shape[0]) < config.outlier_fraction] = config.outlier_scale
    if out is None:
        out = np.empty_like(p)
    _sample_odometry_kernel(p, o0, o1, config.alphas, float(config.min_trans), normals, scales, out)
    return out


def motion_model_odometry(x_curr, odom_prev, odom_curr, x_prev,
                          config: OdometryMotionConfig = OdometryMotionConfig()) -> np.ndarray:
    """Density ``p(x_t | u_t, x_{t−1})`` of *Probabilistic Robotics* Table 5.5, row by row.

    Parameters
    ----------
    x_curr, x_prev : (N, 3) or (3,) arrays
        Hypothesised poses at t and t−1.
    odom_prev, odom_curr : (3,) arrays
        The odometry reading ``u_t = (ū_{t−1}, ū_t)``.

    Returns
    -------
    (N,) float64: product of the three Gaussian densities over (δrot1, δtrans, δrot2) [1/(rad²·m)]
    (the book's output; it is a density over the motion parameters, not over ``(x, y, θ)``).
    """
    xc = _poses(np.atleast_2d(x_curr), "x_curr")
    xp = _poses(np.atleast_2d(x_prev), "x_prev")
    if xp.shape[0] == 1 and xc.shape[0] > 1:
        xp = np.repeat(xp, xc.shape[0], axis=0)
    if xp.shape != xc.shape:
        raise InputError(f"x_prev {xp.shape} and x_curr {xc.shape} do not match", field="x_prev")
    o0 = _pose3(odom_prev, "odom_prev")
    o1 = _pose3(odom_curr, "odom_curr")
    out = np.empty(xc.shape[0])
    _density_kernel(xp, xc, o0, o1, config.alphas, float(config.min_trans), out)
    return out

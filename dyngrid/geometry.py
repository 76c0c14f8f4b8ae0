"""SE(2) pose algebra on arrays of poses ``(..., 3)`` = ``(x [m], y [m], theta [rad])``.

``oplus``/``ominus`` are the compounding operators of Smith, Self & Cheeseman (1990) as used in
Kümmerle et al. (2009): ``a ⊕ b`` expresses ``b`` (given in the frame of ``a``) in the world frame,
``a ⊖ b`` is ``b`` expressed in the frame of ``a`` (i.e. ``a⁻¹ ∘ b``).
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from dyngrid.config import NJIT


def wrap_angle(theta):
    """Wrap angles [rad] to (−π, π]; the one wrapping function of dyngrid."""
    t = np.asarray(theta, dtype=float)
    w = np.pi - np.mod(np.pi - t, 2.0 * np.pi)
    return w if w.ndim else float(w)


@njit(**NJIT)
def wrap_angle_scalar(theta: float) -> float:
    """:func:`wrap_angle` of one angle [rad], callable from numba kernels (the same formula)."""
    return math.pi - ((math.pi - theta) % (2.0 * math.pi))


def oplus(a, b):
    """Pose composition ``a ⊕ b`` for arrays of shape ``(..., 3)`` (broadcasting)."""
    a = np.asarray(a, dtype=float)
    b = np.asarray(b, dtype=float)
    c, s = np.cos(a[..., 2]), np.sin(a[..., 2])
    x = a[..., 0] + c * b[..., 0] - s * b[..., 1]
    y = a[..., 1] + s * b[..., 0] + c * b[..., 1]
    th = wrap_angle(a[..., 2] + b[..., 2])
    return np.stack([x, y, np.asarray(th)], axis=-1)


def ominus(a, b):
    """Relative pose ``a ⊖ b = a⁻¹ ⊕ b``: pose ``b`` seen from the frame of ``a``."""
    a = np.asarray(a, dtype=float)
    b = np.asarray(b, dtype=float)
    c, s = np.cos(a[..., 2]), np.sin(a[..., 2])
    dx = b[..., 0] - a[..., 0]
    dy = b[..., 1] - a[..., 1]
    x = c * dx + s * dy
    y = -s * dx + c * dy
    th = wrap_angle(b[..., 2] - a[..., 2])
    return np.stack([x, y, np.asarray(th)], axis=-1)


def inverse(a):
    """Inverse pose ``a⁻¹`` so that ``a ⊕ a⁻¹ = 0``."""
    a = np.asarray(a, dtype=float)
    return ominus(a, np.zeros_like(a))


def transform_points(pose, pts):
    """Transform points ``(..., 2)`` from the frame of ``pose`` (3,) into the world frame."""
    pose = np.asarray(pose, dtype=float)
    pts = np.asarray(pts, dtype=float)
    c, s = np.cos(pose[2]), np.sin(pose[2])
    x = pose[0] + c * pts[..., 0] - s * pts[..., 1]
    y = pose[1] + s * pts[..., 0] + c * pts[..., 1]
    return np.stack([x, y], axis=-1)


def quat_from_yaw(theta):
    """Quaternion ``(qx, qy, qz, qw)`` of a rotation by ``theta`` [rad] about z."""
    t = np.asarray(theta, dtype=float)
    z = np.zeros_like(t)
    return np.stack([z, z, np.sin(t / 2.0), np.cos(t / 2.0)], axis=-1)


def yaw_from_quat(q):
    """Yaw [rad] of quaternions ``(..., 4)`` ordered ``(qx, qy, qz, qw)`` (roll/pitch ignored)."""
    q = np.asarray(q, dtype=float)
    qx, qy, qz, qw = q[..., 0], q[..., 1], q[..., 2], q[..., 3]
    return np.arctan2(2.0 * (qw * qz + qx * qy), 1.0 - 2.0 * (qy * qy + qz * qz))

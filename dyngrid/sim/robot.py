"""The simulated robot: route following, odometry with systematic and random error, laser noise.

Motion: a differential-drive robot that turns in place towards the next waypoint at ``turn_rate`` [rad/s]
and then drives straight to it at ``speed`` [m/s] (exact, piecewise constant velocities).

Odometry: between two scans the true motion is decomposed as in *Probabilistic Robotics* Table 5.6
(δrot1, δtrans, δrot2); the measured increment applies the systematic calibration errors and then adds
zero-mean Gaussian noise with the variances of that table, and the odometry pose is compounded from the
measured increments, starting at ``(0, 0, 0)``.

Laser: exact ranges from :func:`dyngrid.sim.render.render`, Gaussian range noise, dropouts reported as max
range and spurious short readings; each beam gets a label saying what produced it.
"""

from __future__ import annotations

import math

import numpy as np

from dyngrid.geometry import oplus, wrap_angle

# Beam labels (what produced a reading).
NO_RETURN, HIT_STATIC, HIT_SEMI_STATIC, HIT_DYNAMIC, DROPOUT, SPURIOUS = 0, 1, 2, 3, 4, 5
LABEL_NAMES = ("no_return", "static", "semi_static", "dynamic", "dropout", "spurious")


def follow_route(route, speed: float, turn_rate: float, rate_hz: float, heading0: float | None = None):
    """Sample the true trajectory of the turn-then-drive robot at the scan rate.

    Parameters
    ----------
    route : (K, 2) array
        Waypoints [m]; the robot starts at the first facing the second (or ``heading0`` [rad]).
    speed, turn_rate : float
        Driving speed [m/s] and turning rate [rad/s].
    rate_hz : float
        Scan rate [Hz].

    Returns
    -------
    t : (N,) float64
        Scan times [s] from the start, ``k / rate_hz``.
    poses : (N, 3) float64
        True robot poses at those times.
    tv, rv : (N,) float64
        Commanded translational [m/s] and rotational [rad/s] velocities at those times.
    """
    route = np.asarray(route, dtype=float)
    keep = np.ones(len(route), dtype=bool)
    keep[1:] = np.hypot(*np.diff(route, axis=0).T) > 1e-9
    route = route[keep]
    if len(route) < 2:
        raise ValueError("a route needs at least two distinct waypoints")
    th = math.atan2(route[1, 1] - route[0, 1], route[1, 0] - route[0, 0]) if heading0 is None else heading0
    # primitives: (t_start, duration, x, y, th, v, w)
    prims = []
    t = 0.0
    x, y = float(route[0, 0]), float(route[0, 1])
    for k in range(1, len(route)):
        gx, gy = float(route[k, 0]), float(route[k, 1])
        want = math.atan2(gy - y, gx - x)
        dth = float(wrap_angle(want - th))
        if abs(dth) > 1e-9:
            dur = abs(dth) / turn_rate
            prims.append((t, dur, x, y, th, 0.0, math.copysign(turn_rate, dth)))
            t += dur
            th = want
        dist = math.hypot(gx - x, gy - y)
        dur = dist / speed
        prims.append((t, dur, x, y, th, speed, 0.0))
        t += dur
        x, y = gx, gy
    prims.append((t, 0.0, x, y, th, 0.0, 0.0))
    P = np.array(prims)
    n = int(math.floor(t * rate_hz + 1e-9)) + 1
    from dyngrid.limits import MAX_SCANS_PER_SESSION

    if n > MAX_SCANS_PER_SESSION:
        from dyngrid.errors import InputError

        raise InputError(f"the route takes {t:,.0f} s: {n:,} scans at {rate_hz:g} Hz, more than "
                         f"{MAX_SCANS_PER_SESSION:,} per session (dyngrid.limits.MAX_SCANS_PER_SESSION)",
                         field="laser.rate_hz")
    ts = np.arange(n, dtype=np.float64) / rate_hz
    idx = np.clip(np.searchsorted(P[:, 0], ts, side="right") - 1, 0, len(P) - 1)
    dt = np.minimum(ts - P[idx, 0], P[idx, 1])
    v, w = P[idx, 5], P[idx, 6]
    th0 = P[idx, 4]
    poses = np.empty((n, 3))
    poses[:, 0] = P[idx, 2] + v * dt * np.cos(th0)
    poses[:, 1] = P[idx, 3] + v * dt * np.sin(th0)
    poses[:, 2] = wrap_angle(th0 + w * dt)
    return ts, poses, v.copy(), w.copy()


def simulate_odometry(poses, spec, rng: np.random.Generator):
    """Odometry poses ``(N, 3)`` measured along the true ``poses`` (starts at the origin).

    Parameters
    ----------
    poses : (N, 3) array
        True robot poses at the scans.
    spec : OdometrySpec
        Systematic errors and the α1..α4 of *Probabilistic Robotics* Table 5.6.
    rng : numpy.random.Generator
    """
    poses = np.asarray(poses, dtype=float)
    n = len(poses)
    d = np.diff(poses, axis=0)
    trans = np.hypot(d[:, 0], d[:, 1])
    rot1 = np.where(trans > 1e-6, wrap_angle(np.arctan2(d[:, 1], d[:, 0]) - poses[:-1, 2]), 0.0)
    rot2 = wrap_angle(poses[1:, 2] - poses[:-1, 2] - rot1)
    # systematic part
    m_trans = trans * (1.0 + spec.trans_scale_error)
    m_rot1 = rot1 * (1.0 + spec.rot_scale_error)
    m_rot2 = rot2 * (1.0 + spec.rot_scale_error) + spec.drift_per_m * trans
    # random part (Table 5.6 variances, evaluated on the true increments)
    z = rng.standard_normal((max(n - 1, 0), 3))
    s_rot1 = np.sqrt(spec.alpha1 * rot1 ** 2 + spec.alpha2 * trans ** 2)
    s_trans = np.sqrt(spec.alpha3 * trans ** 2 + spec.alpha4 * (rot1 ** 2 + rot2 ** 2))
    s_rot2 = np.sqrt(spec.alpha1 * rot2 ** 2 + spec.alpha2 * trans ** 2)
    m_rot1 = m_rot1 + s_rot1 * z[:, 0]
    m_trans = m_trans + s_trans * z[:, 1]
    m_rot2 = m_rot2 + s_rot2 * z[:, 2]
    odom = np.zeros((n, 3))
    inc = np.stack([m_trans * np.cos(m_rot1), m_trans * np.sin(m_rot1), m_rot1 + m_rot2], axis=-1)
    for k in range(1, n):
        odom[k] = oplus(odom[k - 1], inc[k - 1])
    return odom


def corrupt_ranges(true_ranges, hit_category, spec, rng: np.random.Generator):
    """Noisy laser readings and a label per beam.

    Parameters
    ----------
    true_ranges : (N, B) float64
        Exact ranges [m] (``>= spec.max_range`` where nothing was hit).
    hit_category : (N, B) int8
        Category of the object hit (0 static, 1 semi-static, 2 dynamic), −1 for none.
    spec : LaserSpec
    rng : numpy.random.Generator

    Returns
    -------
    ranges : (N, B) float64
        ``r + N(0, σ²)`` clipped to ``[min_range, max_range]``; dropouts (probability ``p_dropout``) read
        ``max_range``; spurious readings (probability ``p_spurious``) are uniform in ``[min_range, r)``.
    labels : (N, B) int8
        One of NO_RETURN, HIT_STATIC, HIT_SEMI_STATIC, HIT_DYNAMIC, DROPOUT, SPURIOUS.
    """
    r = np.asarray(true_ranges, dtype=float)
    shape = r.shape
    hit = hit_category >= 0
    noise = rng.standard_normal(shape) * spec.sigma
    u_drop = rng.random(shape)
    u_spur = rng.random(shape)
    u_val = rng.random(shape)
    labels = np.where(hit, hit_category + 1, NO_RETURN).astype(np.int8)
    out = np.where(hit, r + noise, spec.max_range)
    drop = hit & (u_drop < spec.p_dropout)
    out[drop] = spec.max_range
    labels[drop] = DROPOUT
    spur = (u_spur < spec.p_spurious) & ~drop
    upper = np.minimum(r, spec.max_range)
    out[spur] = spec.min_range + u_val[spur] * np.maximum(upper[spur] - spec.min_range, 0.0)
    labels[spur] = SPURIOUS
    out = np.clip(out, spec.min_range, spec.max_range)
    # a noisy hit that reaches max range reads as "no return"
    labels[(out >= spec.max_range) & (labels != DROPOUT) & (labels != SPURIOUS)] = NO_RETURN
    return out, labels

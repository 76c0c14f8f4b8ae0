"""The odometry's direction of travel checked against the scans.

Wheel odometry that reports the speed's magnitude reads a robot reversing as driving forward by the same
distance with the same turn (the public Freiburg 079 CARMEN log does so again and again).  No motion noise
model around the forward step proposes the backward one, and a filter that only proposes the forward step
drifts forward along a corridor while the robot backs out of it.

Before each prediction the filter asks the two consecutive scans which way the robot went: the current scan's
end points are placed in the previous scan's frame under the odometry's step and under the same step with its
translation reversed, and each placement is scored by the mean Gaussian kernel of each point's distance to
the nearest point of the previous scan (a point-to-point scan-matching score, Lu & Milios 1997; Olson,
"Real-time correlative scan matching", ICRA 2009, for the kernel), maximised over a few rotations around the
odometry's turn.  The reversed step replaces the odometry's when its score exceeds the forward one's by
``margin``.  The check only chooses between the two hypotheses; it does not replace the motion model.

How often it finds the real logs' reversals, and what it costs: ``docs/real-logs.md`` (``python
benchmarks/odometry_direction.py``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numba import njit

from dyngrid.config import NJIT
from dyngrid.errors import OptionError
from dyngrid.geometry import inverse, ominus, oplus


@dataclass(frozen=True)
class DirectionCheckConfig:
    """Options of :class:`DirectionCheck`.

    Parameters
    ----------
    sigma : float
        [m] σ of the Gaussian kernel of a point's distance to the previous scan.
    margin : float
        The reversed step is taken when its score (a mean in [0, 1]) exceeds the forward step's by this.
    min_trans : float
        [m] steps shorter than this are not checked (both hypotheses then place the scan almost alike).
    max_rotation : float
        [rad] the rotations searched around the odometry's turn span ± this, in ``rotation_steps`` steps.
    rotation_steps : int
        Rotations searched (odd, so the odometry's own turn is one of them).
    max_points : int
        At most this many end points of each scan are used (evenly spread over the beams).
    """

    sigma: float = 0.1
    margin: float = 0.1
    min_trans: float = 0.1
    max_rotation: float = math.radians(3.0)
    rotation_steps: int = 5
    max_points: int = 180

    def __post_init__(self):
        if not (self.sigma > 0 and self.margin >= 0 and self.min_trans >= 0 and self.max_rotation >= 0):
            raise OptionError("direction check: sigma must be > 0; margin, min_trans, max_rotation >= 0")
        if not (self.rotation_steps >= 1 and self.rotation_steps % 2 == 1):
            raise OptionError(f"direction check: rotation_steps must be odd and >= 1, got {self.rotation_steps}")
        if self.max_points < 3:
            raise OptionError(f"direction check: max_points must be >= 3, got {self.max_points}")


@njit(**NJIT)
def _placement_score(ref, query, x, y, th, inv_two_sigma2, cutoff2):
    """Mean over ``query`` (m, 2) placed at ``(x, y, th)`` of ``exp(−d²/2σ²)``, d the distance to the
    nearest point of ``ref`` (n, 2) (0 beyond the cut-off)."""
    c = math.cos(th)
    s = math.sin(th)
    acc = 0.0
    for j in range(query.shape[0]):
        px = x + c * query[j, 0] - s * query[j, 1]
        py = y + s * query[j, 0] + c * query[j, 1]
        best = cutoff2
        for i in range(ref.shape[0]):
            dx = ref[i, 0] - px
            dy = ref[i, 1] - py
            d2 = dx * dx + dy * dy
            if d2 < best:
                best = d2
        if best < cutoff2:
            acc += math.exp(-best * inv_two_sigma2)
    return acc / max(query.shape[0], 1)


@njit(**NJIT)
def best_placement_score(ref, query, step, rotations, inv_two_sigma2, cutoff2):
    """:func:`_placement_score` of ``query`` at the laser-frame ``step`` (3,), maximised over the heading
    offsets ``rotations`` [rad]."""
    top = 0.0
    for r in range(rotations.size):
        v = _placement_score(ref, query, step[0], step[1], step[2] + rotations[r], inv_two_sigma2, cutoff2)
        if v > top:
            top = v
    return top


class DirectionCheck:
    """Chooses, at each filter step, between the odometry's step and the same step driven backwards.

    Parameters
    ----------
    angles : (B,) array
        Beam angles [rad] of the ranges passed to :meth:`step`.
    max_range : float
        [m] readings at or beyond it carry no point.
    laser_offset : (3,) array
        Laser pose in the robot frame.
    """

    def __init__(self, angles, max_range: float, laser_offset=(0.0, 0.0, 0.0),
                 config: DirectionCheckConfig = DirectionCheckConfig()):
        angles = np.asarray(angles, dtype=np.float64)
        self.config = config
        self.max_range = float(max_range)
        self.offset = np.asarray(laser_offset, dtype=np.float64).reshape(3)
        self._off_inv = inverse(self.offset)
        B = angles.size
        self._sel = np.unique(np.round(np.linspace(0, B - 1, min(B, config.max_points))).astype(np.int64))
        self._cos = np.cos(angles[self._sel])
        self._sin = np.sin(angles[self._sel])
        k = config.rotation_steps // 2
        self._rot = np.linspace(-config.max_rotation, config.max_rotation, config.rotation_steps) if k else \
            np.zeros(1)
        self._inv2s2 = 1.0 / (2.0 * config.sigma ** 2)
        self._cut2 = (3.0 * config.sigma) ** 2
        #: filter steps checked, and those whose translation was reversed
        self.checked = 0
        self.reversed = 0

    def _points(self, ranges) -> np.ndarray:
        r = np.asarray(ranges, dtype=np.float64)[self._sel]
        ok = np.isfinite(r) & (r > 0.0) & (r < self.max_range)
        return np.ascontiguousarray(np.column_stack([r[ok] * self._cos[ok], r[ok] * self._sin[ok]]))

    def _laser_step(self, u) -> np.ndarray:
        return np.ascontiguousarray(oplus(oplus(self._off_inv, u), self.offset), dtype=np.float64)

    def scores(self, odom_prev, odom_curr, ranges_prev, ranges_curr) -> tuple[float, float]:
        """``(forward, reversed)`` placement scores of the current scan in the previous one's frame."""
        u = ominus(np.asarray(odom_prev, dtype=np.float64), np.asarray(odom_curr, dtype=np.float64))
        return self._scores(u, ranges_prev, ranges_curr)

    def _scores(self, u, ranges_prev, ranges_curr) -> tuple[float, float]:
        ref = self._points(ranges_prev)
        query = self._points(ranges_curr)
        if ref.shape[0] < 3 or query.shape[0] < 3:
            return 0.0, 0.0
        rev = np.array([-u[0], -u[1], u[2]])
        f = best_placement_score(ref, query, self._laser_step(u), self._rot, self._inv2s2, self._cut2)
        b = best_placement_score(ref, query, self._laser_step(rev), self._rot, self._inv2s2, self._cut2)
        return float(f), float(b)

    def step(self, odom_prev, odom_curr, ranges_prev, ranges_curr) -> np.ndarray:
        """The odometry pose to predict to from ``odom_prev``: ``odom_curr``, or, when the scans say the robot
        drove the step backwards, ``odom_prev ⊕ (−Δx, −Δy, Δθ)``."""
        o0 = np.asarray(odom_prev, dtype=np.float64)
        o1 = np.asarray(odom_curr, dtype=np.float64)
        u = ominus(o0, o1)
        if math.hypot(u[0], u[1]) < self.config.min_trans:
            return o1
        self.checked += 1
        f, b = self._scores(u, ranges_prev, ranges_curr)
        if b > f + self.config.margin:
            self.reversed += 1
            return oplus(o0, np.array([-u[0], -u[1], u[2]]))
        return o1

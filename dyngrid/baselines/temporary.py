"""MCL-TM: Monte Carlo localization with temporary maps (Meyer-Delius, Hess, Grisetti & Burgard 2010,
"Temporary maps for robust localization in semi-static environments", IROS), as described in
``docs/algorithms.md`` §6 and used as a baseline by Tipaldi et al. (2013, Sec. 6.2).

MCL on the static map.  When many beams are unexplained by it at the current estimate — much *shorter*
than expected, ``z < ẑ − δ`` for more than ``start_fraction`` of the beams — a temporary local grid is started,
anchored at the current pose estimate.  It is updated with every scan from the *estimated* pose (log-odds,
Probabilistic Robotics Table 9.1) and the expected ranges come from the temporary map where it has observed
cells, from the static map elsewhere.  It is dropped when the estimate leaves its area (``radius`` from the
anchor) or when the static map explains the scans again (unexplained fraction below ``stop_fraction`` for
``stop_updates`` updates in a row).  The temporary map is built from the pose estimate, so a wrong estimate
at its start cannot be recovered — its known weakness (Tipaldi et al., Sec. 6.2).

In global localization the temporary map starts only after the filter has converged ("MCL-TM relies on
MCL-S before convergence").
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from dyngrid.errors import OptionError
from dyngrid.grid.gridmap import GridMap
from dyngrid.pf.mcl import MCL, MCLConfig, UpdateInfo
from dyngrid.motion.odometry import OdometryMotionConfig


@dataclass(frozen=True)
class TemporaryMapConfig:
    """Options of MCL-TM.

    Parameters
    ----------
    delta : float
        A beam is unexplained when ``z < ẑ − delta`` at the estimate [m].
    start_fraction, stop_fraction : float
        Start a temporary map above this unexplained fraction; stop below ``stop_fraction``...
    stop_updates : int
        ... for this many updates in a row.
    radius : float
        The temporary map covers this radius around its anchor [m]; leaving it drops the map.
    l_occ, l_free, l_min, l_max : float
        Log-odds of a hit / miss and the clamping bounds of the temporary map.
    occ_thresh : float
        Ray-casting occupancy threshold (0.6, as every method in the paper).
    require_convergence : bool
        Only start a temporary map once the filter's covariance passes the paper's convergence test.
    """

    delta: float = 0.5
    start_fraction: float = 0.2
    stop_fraction: float = 0.05
    stop_updates: int = 5
    radius: float = 10.0
    l_occ: float = float(np.log(0.7 / 0.3))
    l_free: float = float(np.log(0.4 / 0.6))
    l_min: float = -2.0
    l_max: float = 3.5
    occ_thresh: float = 0.6
    require_convergence: bool = True

    def __post_init__(self):
        if not (0 <= self.stop_fraction <= self.start_fraction <= 1):
            raise OptionError("need 0 <= stop_fraction <= start_fraction <= 1")
        if not (self.radius > 0 and self.delta >= 0 and self.stop_updates >= 1):
            raise OptionError("radius must be > 0, delta >= 0, stop_updates >= 1")


class TemporaryMapMCL(MCL):
    """MCL-TM over ``gridmap`` (see module docstring).

    ``sensor_factory(gridmap) -> sensor`` builds the beam model on a map (the static map at first, the
    static map overlaid with the temporary map while one is active).
    """

    def __init__(self, gridmap: GridMap, sensor_factory, angles, max_range: float, laser_offset=(0.0, 0.0, 0.0),
                 motion: OdometryMotionConfig = OdometryMotionConfig(), config: MCLConfig = MCLConfig(),
                 tm: TemporaryMapConfig = TemporaryMapConfig(), rng: np.random.Generator | None = None):
        self._factory = sensor_factory
        self._static_sensor = sensor_factory(gridmap)
        super().__init__(gridmap, self._static_sensor, angles, laser_offset, motion, config, rng)
        self.tm = tm
        self.max_range = float(max_range)
        self.static_map = gridmap
        self.logodds: np.ndarray | None = None
        self.anchor: np.ndarray | None = None
        self._calm = 0
        self.started = 0
        self.unexplained: list[float] = []

    # ----------------------------------------------------------------------------- helpers
    def _combined_map(self) -> GridMap:
        p = np.asarray(self.static_map.prob, dtype=np.float64).copy()
        seen = self.logodds != 0.0
        p[seen] = 1.0 - 1.0 / (1.0 + np.exp(self.logodds[seen]))
        return self.static_map.with_prob(p.astype(np.float32))

    def _converged(self) -> bool:
        c = self.cov
        if not np.all(np.isfinite(c)):
            return False
        return np.linalg.det(c[:2, :2]) < 0.5 and c[2, 2] < 0.3

    def _unexplained_fraction(self, ranges) -> float:
        """Fraction of beams much shorter than expected at the estimate, in the *static* map."""
        from dyngrid.pf.mcl import _laser_poses_kernel

        lp = np.empty((1, 3))
        _laser_poses_kernel(self.mean[None, :].astype(np.float64), self.laser_offset, lp)
        zhat = self._static_sensor.raycaster.cast(lp, self.angles)[0]
        z = np.minimum(np.asarray(ranges, dtype=np.float64), self.max_range)
        return float(np.mean(z < zhat - self.tm.delta))

    def _integrate(self, ranges) -> None:
        """Log-odds update of the temporary map with the scan from the estimated pose."""
        from dyngrid.grid.traversal import GridGeometry, scan_observations
        from dyngrid.pf.mcl import _laser_poses_kernel

        lp = np.empty((1, 3))
        _laser_poses_kernel(self.mean[None, :].astype(np.float64), self.laser_offset, lp)
        geo = GridGeometry.of(self.static_map)
        obs = scan_observations(lp, self.angles, np.asarray(ranges, dtype=np.float64)[None, :], geo,
                                self.max_range)
        cells, hit = obs.cells, obs.hit.astype(bool)
        # only inside the temporary map's area
        xy = self.static_map.cell_to_world(cells % self.static_map.width, cells // self.static_map.width)
        inside = np.hypot(xy[:, 0] - self.anchor[0], xy[:, 1] - self.anchor[1]) <= self.tm.radius
        flat = self.logodds.ravel()
        c, h = cells[inside], hit[inside]
        flat[c] = np.clip(flat[c] + np.where(h, self.tm.l_occ, self.tm.l_free), self.tm.l_min, self.tm.l_max)
        self.weigher.sensor = self._factory(self._combined_map())

    def _drop(self) -> None:
        self.logodds = None
        self.anchor = None
        self._calm = 0
        self.weigher.sensor = self._static_sensor

    @property
    def active(self) -> bool:
        return self.logodds is not None

    # ------------------------------------------------------------------------------ update
    def update(self, odom, ranges, t: float | None = None) -> UpdateInfo:
        info = super().update(odom, ranges)
        if not info.updated:
            return info
        frac = self._unexplained_fraction(ranges)
        self.unexplained.append(frac)
        if self.active:
            if math.hypot(self.mean[0] - self.anchor[0], self.mean[1] - self.anchor[1]) > self.tm.radius:
                self._drop()
            else:
                self._calm = self._calm + 1 if frac < self.tm.stop_fraction else 0
                if self._calm >= self.tm.stop_updates:
                    self._drop()
                else:
                    self._integrate(ranges)
        elif frac > self.tm.start_fraction and (not self.tm.require_convergence or self._converged()):
            self.logodds = np.zeros(self.static_map.shape, dtype=np.float64)
            self.anchor = self.mean[:2].copy()
            self.started += 1
            self._integrate(ranges)
        return info

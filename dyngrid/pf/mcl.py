"""Monte Carlo localization, *Probabilistic Robotics* Table 8.2, as an orchestrator of pure steps.

One filter update (:meth:`MCL.update`) is::

    x_t^[i]  ~ sample_motion_model_odometry(u_t, x_{t-1}^[i])        (Table 5.6, dyngrid.motion.odometry)
    log w^[i] += weigher(x_t^[i] ⊕ laser_offset, z_t)                  (sensor model, e.g. BZ beam model)
    normalise in log space (subtract the max, exponentiate, divide by the sum)
    resample (low-variance, Table 4.4) when N_eff < ratio·N            (dyngrid.pf.resample)
    estimate = weighted mean pose (circular heading) and covariance    (dyngrid.pf.stats)

As in AMCL the filter only updates when the odometry moved at least ``update_min_d`` [m] or turned
``update_min_a`` [rad] since the last update; both 0 means "every scan".  The motion since the last update is
then applied in one sample (AMCL does the same).  Initialisation is uniform over the map's free cells
(global localization) or Gaussian around a pose (tracking; the paper uses covariance diag(1, 1, 0.5)).

The sensor is pluggable: anything with ``log_likelihood(laser_poses (N,3), ranges (B,), angles (B,),
beam_mask=None) -> (N,)`` (see :class:`SensorWeigher`), or a *weigher* object
``weigher(laser_poses, ranges, angles, weights) -> (N,) log-likelihoods`` for methods that need the
particle weights (e.g. the per-scan beam rejection of :mod:`dyngrid.pf.methods`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numba import njit

from dyngrid.config import NJIT
from dyngrid.errors import InputError, OptionError
from dyngrid.geometry import wrap_angle, wrap_angle_scalar
from dyngrid.motion.odometry import OdometryMotionConfig, sample_motion_model_odometry
from dyngrid.pf.kld import KLDConfig, heaviest_cluster, kld_resample_indexes
from dyngrid.pf.odomcheck import DirectionCheck, DirectionCheckConfig
from dyngrid.pf.resample import RESAMPLERS, neff, resample_indexes
from dyngrid.pf.stats import weighted_mean_and_covariance


@dataclass(frozen=True)
class MCLConfig:
    """Filter options.

    Parameters
    ----------
    particles : int
        Number of particles N (fixed; no KLD adaptation).
    resample_ratio : float
        Resample when ``N_eff < resample_ratio · N`` (0.5); 1 resamples at every update.
    resampler : str
        ``"systematic"`` (low-variance, default), ``"stratified"`` or ``"multinomial"``.
    update_min_d : float
        Filter update after this much odometric translation [m] (dyngrid default 0.1 m; AMCL 0.2 m).
    update_min_a : float
        ... or this much rotation [rad] (dyngrid default 0.1 rad; AMCL π/6).  Both 0: every scan.
    init_cov : tuple of 3 floats
        Diagonal of the Gaussian initial covariance for tracking [m², m², rad²] (the paper: 1, 1, 0.5).
    likelihood_scale : float
        Exponent s ∈ (0, 1] of the scan likelihood, ``w ∝ w · p(z|x)^s`` (1 = Table 8.2).  Beams of one scan
        are not independent and the map is imperfect, so the product over beams is over-confident; s < 1
        tempers it (GMapping's ``ogain`` plays the same role).  A departure from the book, off by default.
    inside_map : bool
        The map prior p(x | m) of Probabilistic Robotics Sec. 5.6 ("motion and maps"), in its weakest form: a
        particle whose position lies outside the map's grid gets weight 0.  Without it a robot that sees
        almost nothing (max-range readings in an open place) is explained best from off the map, where
        every beam is expected to return nothing.  False: the book's Table 8.2 unchanged.
    recovery_alpha_slow, recovery_alpha_fast : float
        Augmented MCL (Probabilistic Robotics Table 8.3; AMCL's ``recovery_alpha_slow/fast``): short- and
        long-term averages of the scan likelihood, ``w ← w + α (w_avg − w)``; at each resampling every
        particle is replaced by a uniform draw over the free cells with probability
        ``max(0, 1 − w_fast / w_slow)``, so a filter that converged on a look-alike place recovers when the
        scans stop fitting.  As in AMCL both averages restart after an injection.  0, 0 (default): off.
        When on, ``0 < slow < fast <= 1`` (AMCL suggests 0.001 and 0.1).
    ess_target : float
        Adaptive tempering (:func:`adaptive_tempering_exponent`): each scan's likelihood enters as
        ``p(z | x)^β`` with the largest β ≤ 1 that keeps the conditional effective sample size at least
        ``ess_target · N``.  The beams of a scan are far from independent and the map is never exact, so the
        product over 180 beams can differ by hundreds of nats between particles a few centimetres apart; one
        such scan reduces the particle set to a single pose, and a few bad scans (people, glass, a scan out of
        step with its odometry) then leave the filter on a pose it cannot leave.  With tempering one scan
        removes at most that share of the set, and consistent scans still concentrate it update by update.
        0: off (β = 1 always, Table 8.2).  Applied after ``likelihood_scale``.
    estimate : {"mean", "cluster"}
        The reported pose: the weighted mean of all particles, or the weighted mean of the heaviest cluster
        of the particle histogram (as Nav2 AMCL reports it; :func:`dyngrid.pf.kld.heaviest_cluster`),
        which stays on the strongest mode of a multimodal set instead of a point between modes.
    kld : KLDConfig or None
        KLD-sampling (Fox 2003; :mod:`dyngrid.pf.kld`): the filter starts with ``kld.n_max`` particles and each
        resampling draws as many as the bound needs, between ``kld.n_min`` and ``kld.n_max`` (AMCL's
        ``min_particles``, ``max_particles``, ``pf_err``, ``pf_z``); ``particles`` is then ignored.  None: a
        fixed count.
    direction_check : DirectionCheckConfig or None
        Check each step's direction of travel against the scans before the prediction
        (:mod:`dyngrid.pf.odomcheck`): where the previous and the current scan say the robot drove the
        odometry's step backwards, the particles move by the reversed step.  None (default): the odometry as
        it is.
    """

    particles: int = 500
    resample_ratio: float = 0.5
    resampler: str = "systematic"
    update_min_d: float = 0.1
    update_min_a: float = 0.1
    init_cov: tuple = (1.0, 1.0, 0.5)
    likelihood_scale: float = 1.0
    inside_map: bool = True
    recovery_alpha_slow: float = 0.0
    recovery_alpha_fast: float = 0.0
    ess_target: float = 0.0
    estimate: str = "mean"
    kld: "KLDConfig | None" = None
    direction_check: "DirectionCheckConfig | None" = None

    @property
    def recovery(self) -> bool:
        """Augmented MCL on (both recovery rates non-zero)."""
        return self.recovery_alpha_slow > 0.0 or self.recovery_alpha_fast > 0.0

    def __post_init__(self):
        if self.kld is not None and not isinstance(self.kld, KLDConfig):
            raise OptionError(f"kld must be a KLDConfig or None, got {type(self.kld).__name__}")
        if self.direction_check is not None and not isinstance(self.direction_check, DirectionCheckConfig):
            raise OptionError("direction_check must be a DirectionCheckConfig or None, got "
                              f"{type(self.direction_check).__name__}")
        if self.estimate not in ("mean", "cluster"):
            raise OptionError(f"estimate must be 'mean' or 'cluster', got {self.estimate!r}")
        if not (0.0 <= self.ess_target < 1.0):
            raise OptionError(f"ess_target must lie in [0, 1), got {self.ess_target!r}")
        if not (0.0 < self.likelihood_scale <= 1.0):
            raise OptionError(f"likelihood_scale must lie in (0, 1], got {self.likelihood_scale!r}")
        if not (isinstance(self.particles, (int, np.integer)) and self.particles >= 1):
            raise OptionError(f"particles must be a positive integer, got {self.particles!r}")
        if not (0.0 <= self.resample_ratio <= 1.0):
            raise OptionError(f"resample_ratio must lie in [0, 1], got {self.resample_ratio!r}")
        if self.resampler not in RESAMPLERS:
            raise OptionError(f"unknown resampler {self.resampler!r}; valid: {', '.join(RESAMPLERS)}")
        if not (self.update_min_d >= 0 and self.update_min_a >= 0):
            raise OptionError("update_min_d and update_min_a must be >= 0")
        if len(self.init_cov) != 3 or not all(v >= 0 for v in self.init_cov):
            raise OptionError(f"init_cov must be 3 variances >= 0, got {self.init_cov!r}")
        a_s, a_f = self.recovery_alpha_slow, self.recovery_alpha_fast
        if (a_s, a_f) != (0.0, 0.0) and not (0.0 < a_s < a_f <= 1.0):
            raise OptionError(f"recovery rates need 0 < recovery_alpha_slow < recovery_alpha_fast <= 1 (or both "
                              f"0 = off), got {a_s!r}, {a_f!r}")


class SensorWeigher:
    """Adapter: a sensor model with ``log_likelihood(laser_poses, ranges, angles, beam_mask=None)``."""

    def __init__(self, sensor):
        if not hasattr(sensor, "log_likelihood"):
            raise OptionError(f"{type(sensor).__name__} has no log_likelihood(laser_poses, ranges, angles)")
        self.sensor = sensor

    def __call__(self, laser_poses, ranges, angles, weights):
        return self.sensor.log_likelihood(laser_poses, ranges, angles)


@njit(**NJIT)
def _laser_poses_kernel(poses: np.ndarray, off: np.ndarray, out: np.ndarray) -> None:
    """``out[i] = poses[i] ⊕ off`` (laser pose of each particle)."""
    c0 = off[0]
    c1 = off[1]
    for i in range(poses.shape[0]):
        c = math.cos(poses[i, 2])
        s = math.sin(poses[i, 2])
        out[i, 0] = poses[i, 0] + c * c0 - s * c1
        out[i, 1] = poses[i, 1] + s * c0 + c * c1
        t = poses[i, 2] + off[2]
        out[i, 2] = wrap_angle_scalar(t)


@njit(**NJIT)
def _normalise_log_kernel(log_w_prev: np.ndarray, loglik: np.ndarray, w_out: np.ndarray) -> float:
    """``w ∝ w_prev · exp(loglik)`` computed in log space; returns the log of the mean likelihood
    ``log Σ w_prev·exp(loglik)`` (the scan's marginal likelihood), −inf when all are −inf/NaN."""
    n = loglik.shape[0]
    m = -math.inf
    for i in range(n):
        v = log_w_prev[i] + loglik[i]
        if v > m:  # NaN compares False: never the max
            m = v
    if m == -math.inf:
        return -math.inf
    s = 0.0
    for i in range(n):
        v = log_w_prev[i] + loglik[i]
        e = math.exp(v - m) if v == v else 0.0
        w_out[i] = e
        s += e
    for i in range(n):
        w_out[i] /= s
    return m + math.log(s)


@njit(**NJIT)
def _cess_kernel(w_prev: np.ndarray, loglik: np.ndarray, beta: float, lmax: float) -> float:
    """Conditional ESS fraction ``(Σ w v)² / Σ w v²`` of the incremental weights ``v = exp(β (ℓ − ℓmax))``
    under the normalised previous weights ``w`` (Zhou, Johansen & Aston 2016, eq. 3.16, divided by N);
    entries with ℓ = −∞ or NaN get v = 0."""
    s1 = 0.0
    s2 = 0.0
    for i in range(loglik.shape[0]):
        v = loglik[i]
        if v == v and v > -math.inf:
            e = math.exp(beta * (v - lmax))
            s1 += w_prev[i] * e
            s2 += w_prev[i] * e * e
    if s2 <= 0.0:
        return 0.0
    return s1 * s1 / s2


@njit(**NJIT)
def adaptive_tempering_exponent(w_prev: np.ndarray, loglik: np.ndarray, target: float) -> float:
    """The largest β ∈ (0, 1] whose conditional ESS fraction is at least ``target`` (bisection, 26 steps).

    Adaptive tempering of sequential Monte Carlo (Jasra, Stephens, Doucet & Tsagaris 2011; Zhou, Johansen &
    Aston 2016): the scan likelihood enters as ``p(z | x)^β`` with β chosen so that one scan can reduce the
    effective sample size by at most the factor ``target``.  β = 1 whenever the scan allows it.
    """
    lmax = -math.inf
    for i in range(loglik.shape[0]):
        if loglik[i] > lmax:
            lmax = loglik[i]
    if lmax == -math.inf:
        return 1.0
    if _cess_kernel(w_prev, loglik, 1.0, lmax) >= target:
        return 1.0
    lo = 0.0
    hi = 1.0
    for _ in range(26):
        mid = 0.5 * (lo + hi)
        if _cess_kernel(w_prev, loglik, mid, lmax) >= target:
            lo = mid
        else:
            hi = mid
    return max(lo, 1e-12)


def moved_enough(last, odom, min_d: float, min_a: float) -> bool:
    """AMCL's update rule: the odometry pose ``odom`` moved ``≥ min_d`` [m] or turned ``≥ min_a`` [rad] since
    ``last`` (always when ``last`` is None: the first scan)."""
    if last is None:
        return True
    d = math.hypot(odom[0] - last[0], odom[1] - last[1])
    a = abs(math.remainder(odom[2] - last[2], 2.0 * math.pi))
    return d >= min_d or a >= min_a


@dataclass
class UpdateInfo:
    """What one call of :meth:`MCL.update` did."""

    updated: bool
    resampled: bool = False
    neff: float = float("nan")
    log_marginal: float = float("nan")


class MCL:
    """Monte Carlo localization (Table 8.2) over a fixed map.

    Parameters
    ----------
    gridmap : dyngrid.grid.GridMap
        Used for the uniform initialisation over free cells.
    weigher : callable or sensor model
        ``weigher(laser_poses, ranges, angles, weights) -> (N,)`` log-likelihoods, or a sensor model with
        ``log_likelihood(...)`` (wrapped in :class:`SensorWeigher`).
    angles : (B,) array
        Bearings of the beams given to :meth:`update` in the laser frame [rad].
    laser_offset : (3,) array
        Laser pose in the robot frame.
    motion : OdometryMotionConfig
    config : MCLConfig
    rng : numpy.random.Generator
        The filter's only source of randomness.
    """

    def __init__(self, gridmap, weigher, angles, laser_offset=(0.0, 0.0, 0.0),
                 motion: OdometryMotionConfig = OdometryMotionConfig(), config: MCLConfig = MCLConfig(),
                 rng: np.random.Generator | None = None):
        if rng is None:
            raise OptionError("MCL needs a numpy.random.Generator (rng=np.random.default_rng(seed))")
        self.gridmap = gridmap
        self.weigher = weigher if not hasattr(weigher, "log_likelihood") else SensorWeigher(weigher)
        self.angles = np.ascontiguousarray(angles, dtype=np.float64)
        self.laser_offset = np.asarray(laser_offset, dtype=np.float64).reshape(3)
        self.motion = motion
        self.config = config
        self.rng = rng
        n = config.particles if config.kld is None else config.kld.n_max
        self.particles = np.zeros((n, 3))
        self.weights = np.full(n, 1.0 / n)
        self._laser = np.empty((n, 3))
        self._odom_last: np.ndarray | None = None
        self._ranges_last: np.ndarray | None = None
        #: :class:`~dyngrid.pf.odomcheck.DirectionCheck` of ``config.direction_check`` (built at the first
        #: update, with the sensor model's max range)
        self.direction_checker = None
        self.mean = np.full(3, np.nan)
        self.cov = np.full((3, 3), np.nan)
        self.updates = 0
        self.resamples = 0
        #: Augmented MCL: log of the slow and fast likelihood averages (None until the first weighting)
        self._lw_slow: float | None = None
        self._lw_fast: float | None = None
        #: particles replaced by uniform draws so far (augmented MCL)
        self.injected = 0
        #: exponent of the last scan likelihood (adaptive tempering; 1 when off)
        self.beta = 1.0

    # ------------------------------------------------------------------ initialisation
    def _uniform_poses(self, n: int, free=None) -> np.ndarray:
        """``n`` poses uniform over the free cells, headings uniform in (−π, π]."""
        free = self.gridmap.free_mask() if free is None else np.asarray(free, dtype=bool)
        iy, ix = np.nonzero(free)
        if iy.size == 0:
            raise InputError("the map has no free cells to spread particles over", self.gridmap.source,
                             field="free_thresh")
        k = self.rng.integers(0, iy.size, n)
        r = self.gridmap.resolution
        ox, oy, _ = self.gridmap.origin
        u = self.rng.random((n, 3))
        out = np.empty((n, 3))
        out[:, 0] = ox + (ix[k] + u[:, 0]) * r
        out[:, 1] = oy + (iy[k] + u[:, 1]) * r
        out[:, 2] = math.pi - 2.0 * math.pi * u[:, 2]
        return out

    def _resize(self, n: int) -> None:
        """Make room for ``n`` particles (KLD-sampling changes the count)."""
        if self.particles.shape[0] != n:
            self.particles = np.zeros((n, 3))
            self.weights = np.full(n, 1.0 / n)
            self._laser = np.empty((n, 3))

    @property
    def initial_particles(self) -> int:
        """Particles of a fresh start: ``particles``, or ``kld.n_max`` with KLD-sampling (as AMCL)."""
        return self.config.particles if self.config.kld is None else self.config.kld.n_max

    def init_uniform(self, free=None) -> None:
        """Global localization: particles uniform over the free cells, heading uniform in (−π, π]."""
        n = self.initial_particles
        self._resize(n)
        self.particles[:] = self._uniform_poses(n, free)
        self.weights[:] = 1.0 / n
        self._lw_slow = self._lw_fast = None
        self._estimate()

    def init_gaussian(self, mean, cov=None) -> None:
        """Tracking: particles ~ N(mean, cov) (default ``diag(config.init_cov)``), headings wrapped."""
        mean = np.asarray(mean, dtype=np.float64).reshape(3)
        if not np.all(np.isfinite(mean)):
            raise InputError(f"initial pose must be finite, got {mean.tolist()}", field="init")
        cov = np.diag(self.config.init_cov) if cov is None else np.asarray(cov, dtype=np.float64)
        n = self.initial_particles
        self._resize(n)
        z = self.rng.standard_normal((n, 3))
        L = np.linalg.cholesky(cov + 1e-15 * np.eye(3))
        self.particles[:] = mean + z @ L.T
        self.particles[:, 2] = wrap_angle(self.particles[:, 2])
        self.weights[:] = 1.0 / n
        self._lw_slow = self._lw_fast = None
        self._estimate()

    # --------------------------------------------------------------------------- steps
    def predict(self, odom_prev, odom_curr) -> None:
        """Move every particle by the sampled odometry increment (Table 5.6)."""
        sample_motion_model_odometry(self.particles, odom_prev, odom_curr, self.motion, self.rng,
                                     out=self.particles)

    def laser_poses(self) -> np.ndarray:
        """World poses of the laser of every particle ``(N, 3)``."""
        _laser_poses_kernel(self.particles, self.laser_offset, self._laser)
        return self._laser

    def weight(self, ranges) -> float:
        """Multiply the weights by the scan likelihood (normalised in log space); returns log p(z | ·)."""
        loglik = np.asarray(self.weigher(self.laser_poses(), ranges, self.angles, self.weights),
                            dtype=np.float64)
        if loglik.shape != self.weights.shape:
            raise OptionError(f"sensor returned shape {loglik.shape}, expected {self.weights.shape}")
        return self._incorporate(loglik)

    def _incorporate(self, loglik: np.ndarray) -> float:
        """Multiply the weights by the scan likelihoods ``exp(loglik)`` (tempered by ``likelihood_scale``,
        zero off the map), normalise in log space, and feed the recovery averages; returns log p(z | ·).
        Shared by every filter built on :class:`MCL` (RBPF-HMM computes its own ``loglik``)."""
        if self.config.likelihood_scale != 1.0:
            loglik = loglik * self.config.likelihood_scale
        loglik = self._map_prior(loglik)
        if self.config.ess_target > 0.0:
            self.beta = adaptive_tempering_exponent(self.weights, np.ascontiguousarray(loglik, dtype=np.float64),
                                                    self.config.ess_target)
            if self.beta != 1.0:
                loglik = loglik * self.beta
        with np.errstate(divide="ignore"):
            lw = np.log(self.weights)
        lm = _normalise_log_kernel(lw, loglik, self.weights)
        if not math.isfinite(lm):  # no particle explains the scan at all: keep the prior weights
            self.weights[:] = 1.0 / self.weights.size
        elif self.config.recovery:
            self._track_likelihood(lm)
        return float(lm)

    def _track_likelihood(self, lm: float) -> None:
        """Table 8.3, lines 8–10, in log space: ``w_avg`` is the scan's mean likelihood ``exp(lm)``."""
        a_s, a_f = self.config.recovery_alpha_slow, self.config.recovery_alpha_fast
        if self._lw_slow is None:
            self._lw_slow = self._lw_fast = lm
            return
        self._lw_slow = float(np.logaddexp(math.log1p(-a_s) + self._lw_slow, math.log(a_s) + lm))
        self._lw_fast = (lm if a_f == 1.0 else
                         float(np.logaddexp(math.log1p(-a_f) + self._lw_fast, math.log(a_f) + lm)))

    def injection_probability(self) -> float:
        """``max(0, 1 − w_fast / w_slow)`` (Table 8.3, line 13); 0 when recovery is off."""
        if not self.config.recovery or self._lw_slow is None:
            return 0.0
        return max(0.0, 1.0 - math.exp(self._lw_fast - self._lw_slow))

    def _map_prior(self, loglik: np.ndarray) -> np.ndarray:
        """``loglik`` with −∞ for particles outside the map's grid (:attr:`MCLConfig.inside_map`)."""
        if not self.config.inside_map:
            return loglik
        g = self.gridmap
        ix, iy = g.world_to_cell(self.particles[:, :2])
        out = (ix < 0) | (iy < 0) | (ix >= g.shape[1]) | (iy >= g.shape[0])
        if out.any():
            loglik = np.where(out, -np.inf, loglik)
        return loglik

    def resample_if_needed(self) -> tuple[bool, float]:
        """Low-variance resampling when ``N_eff < ratio·N``; returns (resampled, N_eff before)."""
        ne = neff(self.weights)
        if self.config.resample_ratio >= 1.0 or ne < self.config.resample_ratio * self.weights.size:
            if self.config.kld is not None:
                idx = kld_resample_indexes(self.weights, self.particles, self.rng, self.config.kld)
                new = self.particles[idx]
                self._resize(idx.size)
                self.particles[:] = new
            else:
                idx = resample_indexes(self.weights, self.rng, self.config.resampler)
                self.particles[:] = self.particles[idx]
            self.weights[:] = 1.0 / self.weights.size
            self.resamples += 1
            self._inject()
            return True, ne
        return False, ne

    def _inject(self) -> np.ndarray:
        """Augmented MCL: replace each particle with probability :meth:`injection_probability` by a uniform
        pose over the free cells; both averages restart after an injection (AMCL's pf_update_resample).
        Returns the indexes of the replaced particles."""
        p = self.injection_probability()
        if p <= 0.0:
            return np.zeros(0, np.int64)
        hit = np.flatnonzero(self.rng.random(self.weights.size) < p)
        if hit.size:
            self.particles[hit] = self._uniform_poses(hit.size)
            self.injected += int(hit.size)
        self._lw_slow = self._lw_fast = None
        return hit

    def _estimate(self) -> None:
        if self.config.estimate == "cluster":
            best = heaviest_cluster(self.particles, self.weights)
            self.mean, self.cov = best.mean, best.cov
        else:
            self.mean, self.cov = weighted_mean_and_covariance(self.particles, self.weights)

    # -------------------------------------------------------------------------- update
    def moved_enough(self, odom) -> bool:
        """AMCL's update rule (:func:`moved_enough`) since the last update."""
        return moved_enough(self._odom_last, odom, self.config.update_min_d, self.config.update_min_a)

    def update(self, odom, ranges) -> UpdateInfo:
        """Feed one scan with its odometry pose; runs a filter update when the robot moved enough.

        The first call weights the particles with the scan without moving them.
        """
        odom = np.asarray(odom, dtype=np.float64).reshape(3)
        if not self.moved_enough(odom):
            return UpdateInfo(False)
        target = self._checked_odometry(odom, ranges)  # also keeps the scan for the next step's check
        if self._odom_last is not None:
            self.predict(self._odom_last, target)
        self._odom_last = odom.copy()
        lm = self.weight(ranges)
        resampled, ne = self.resample_if_needed()
        self._estimate()
        self.updates += 1
        return UpdateInfo(True, resampled, ne, lm)

    def _checked_odometry(self, odom, ranges) -> np.ndarray:
        """The odometry pose to predict to from the last update's: ``odom``, or with ``config.direction_check``
        the pose the scans' direction check gives (:meth:`dyngrid.pf.odomcheck.DirectionCheck.step`).  The
        next step starts from the odometry as read, so a reversed step does not carry over."""
        cfg = self.config.direction_check
        if cfg is None:
            return odom
        ranges = np.asarray(ranges, dtype=np.float64)
        prev, self._ranges_last = self._ranges_last, ranges.copy()
        if prev is None or prev.shape != ranges.shape or self._odom_last is None:
            return odom
        if self.direction_checker is None:
            max_range = getattr(self, "max_range", None)
            if max_range is None:
                max_range = getattr(getattr(self.weigher, "sensor", None), "max_range", None)
            if max_range is None:
                raise OptionError("direction_check needs a sensor model with a max_range")
            self.direction_checker = DirectionCheck(self.angles, float(max_range), self.laser_offset, cfg)
        return self.direction_checker.step(self._odom_last, odom, prev, ranges)

    @property
    def odom_last(self) -> np.ndarray | None:
        """Odometry pose of the last filter update (``None`` before the first)."""
        return None if self._odom_last is None else self._odom_last.copy()

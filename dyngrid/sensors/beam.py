"""Beam models of range finders: Blake–Zisserman robust beam model and the classic beam mixture.

Both compare each measured range ``z`` with the expected range ``ẑ`` ray cast in the map from the laser
pose (:mod:`dyngrid.grid.raycast`) and sum ``log p(z | ẑ)`` over the beams used.

``robust="bz"`` (Tipaldi, Meyer-Delius & Burgard, IJRR 2013)
    ``log p = log(exp(−d²/σ²) + exp(−d_c²/σ²))``, ``d = z − ẑ`` (:mod:`dyngrid.sensors.robust`).

``robust="mixture"`` (Probabilistic Robotics, Thrun, Burgard & Fox 2005, §6.3, eqs. 6.4–6.12, Table 6.1)
    ``p = z_hit·p_hit + z_short·p_short + z_max·p_max + z_rand·p_rand`` with

    * ``p_hit = η·N(z; ẑ, σ_hit²)`` on ``[0, z_max_range]``, ``η = 1/(Φ((z_max_range − ẑ)/σ) − Φ(−ẑ/σ))``
      (eq. 6.4–6.6: the Gaussian truncated to the measurement interval);
    * ``p_short = η·λ·exp(−λz)`` on ``[0, ẑ]``, ``η = 1/(1 − exp(−λẑ))`` (eq. 6.7–6.9; 0 when ẑ = 0);
    * ``p_max = 1`` when ``z = z_max_range`` (eq. 6.10);
    * ``p_rand = 1/z_max_range`` on ``[0, z_max_range)`` (eq. 6.11).

    The weights are used as given (AMCL's defaults sum to 1.1, so we do not force a sum of 1).

Max-range readings (``max_range_policy``)
    A reading ``z ≥ max_range`` (the ray caster's max range) means "no return" and is set to ``max_range``.

    * ``"compare"`` (default): it is compared like any reading with the expected range, which the ray caster
      already truncates at ``max_range``; for the mixture this is the textbook's ``p_max`` term; for BZ a
      max reading where the map predicts max range scores the peak, elsewhere the residual decides.
    * ``"skip"``: max-range readings are left out (as in Table 6.3 for the likelihood field).

Beam selection
    Beams with ``beam_mask`` False (and, with ``"skip"``, max readings) are dropped first; of the remaining
    ones at most ``max_beams`` evenly spaced beams are used (:func:`subsample_beams`), like AMCL's
    ``max_beams``.

The fused kernel ray casts (exact method) and accumulates per particle without storing the ``N × B``
expected ranges; :meth:`BeamModel.expected_ranges` and :meth:`BeamModel.log_likelihood_from_expected`
split the two steps for callers that reject beams for all particles per scan (static + rejection).
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass

import numpy as np
from numba import njit, prange

from dyngrid.config import MAX_RANGE_POLICIES, NJIT, NJIT_PARALLEL, threads_for
from dyngrid.errors import InputError, OptionError
from dyngrid.grid.raycast import _to_metres, cast_fan_exact, check_angles, check_poses
from dyngrid.sensors.robust import bz_floor_distance, bz_logp, check_bz

ROBUST = ("bz", "mixture")

_SQRT2 = math.sqrt(2.0)
_INV_SQRT_2PI = 1.0 / math.sqrt(2.0 * math.pi)

# layout of the float64 parameter vector handed to the kernels
_P_MODEL, _P_INV_SIGMA2, _P_C, _P_SIGMA, _P_ZHIT, _P_ZSHORT, _P_ZMAX, _P_ZRAND, _P_LAMBDA, _P_RANGE = range(10)


def check_beam_use(max_range_policy: str, max_beams) -> None:
    """The options every scan model shares: ``max_range_policy`` one of :data:`MAX_RANGE_POLICIES`,
    ``max_beams`` a positive integer or None; else :class:`OptionError`."""
    if max_range_policy not in MAX_RANGE_POLICIES:
        raise OptionError(f"unknown max_range_policy {max_range_policy!r}; choose one of "
                          f"{', '.join(MAX_RANGE_POLICIES)}")
    if max_beams is not None and (int(max_beams) != max_beams or max_beams < 1):
        raise OptionError(f"max_beams must be a positive integer or None, got {max_beams!r}")


@dataclass(frozen=True)
class BeamModelConfig:
    """Options of the beam model (textbook names; defaults of Nav2 AMCL's ``beam`` model, d_c of the paper).

    Parameters
    ----------
    robust : {"bz", "mixture"}
        Blake–Zisserman robust function, or the four-part mixture.
    sigma_hit : float
        σ [m] of the Gaussian (both models).
    d_c : float
        Blake–Zisserman crossover [m] (1 m as in Tipaldi et al. 2013).
    z_hit, z_short, z_max, z_rand : float
        Mixture weights (≥ 0, not all 0).
    lambda_short : float
        Rate [1/m] of the exponential of unexpected obstacles.
    max_beams : int or None
        Use at most this many evenly spaced beams (None: all).
    max_range_policy : {"compare", "skip"}
        How readings at max range are treated (module docstring).
    """

    robust: str = "bz"
    sigma_hit: float = 0.2
    d_c: float = 1.0
    z_hit: float = 0.5
    z_short: float = 0.05
    z_max: float = 0.05
    z_rand: float = 0.5
    lambda_short: float = 0.1
    max_beams: int | None = None
    max_range_policy: str = "compare"

    def __post_init__(self):
        if self.robust not in ROBUST:
            raise OptionError(f"unknown beam model robust={self.robust!r}; choose one of {', '.join(ROBUST)}")
        check_beam_use(self.max_range_policy, self.max_beams)
        check_bz(self.sigma_hit, self.d_c)
        w = (self.z_hit, self.z_short, self.z_max, self.z_rand)
        if not all(np.isfinite(v) and v >= 0 for v in w) or sum(w) <= 0:
            raise OptionError(f"mixture weights z_hit, z_short, z_max, z_rand must be >= 0 and not all 0, got {w}")
        if not (np.isfinite(self.lambda_short) and self.lambda_short > 0):
            raise OptionError(f"lambda_short must be a positive rate [1/m], got {self.lambda_short!r}")

    def to_dict(self) -> dict:
        return asdict(self)


def subsample_beams(num_beams: int, max_beams: int | None) -> np.ndarray:
    """Indices of at most ``max_beams`` evenly spaced beams out of ``num_beams`` (first and last included).

    ``np.round(np.linspace(0, num_beams − 1, max_beams))``; all beams when ``max_beams`` is None or
    ``≥ num_beams``.  int64, strictly increasing.
    """
    n = int(num_beams)
    if n < 0:
        raise OptionError(f"num_beams must be >= 0, got {num_beams!r}")
    if max_beams is None or max_beams >= n:
        return np.arange(n, dtype=np.int64)
    if max_beams < 1:
        raise OptionError(f"max_beams must be a positive integer or None, got {max_beams!r}")
    if max_beams == 1:
        return np.array([n // 2], dtype=np.int64)
    return np.round(np.linspace(0, n - 1, int(max_beams))).astype(np.int64)


def check_ranges(ranges, num_beams: int | None = None, name: str = "ranges") -> np.ndarray:
    """``(B,)`` float64 ranges [m], finite and ≥ 0, else :class:`InputError` naming the first bad beam."""
    z = np.asarray(ranges, dtype=np.float64)
    if z.ndim != 1:
        raise InputError(f"expected a 1-D array of ranges [m], got shape {z.shape}", field=name)
    if num_beams is not None and z.shape[0] != num_beams:
        raise InputError(f"{z.shape[0]} ranges for {num_beams} beam bearings", field=name)
    bad = ~(np.isfinite(z) & (z >= 0))
    if bad.any():
        i = int(np.flatnonzero(bad)[0])
        raise InputError(f"range {i} is {z[i]!r}; ranges must be finite and >= 0 [m]", field=f"{name}[{i}]")
    return z


def check_mask(beam_mask, num_beams: int) -> np.ndarray:
    if beam_mask is None:
        return np.ones(num_beams, dtype=bool)
    m = np.asarray(beam_mask)
    if m.shape != (num_beams,) or m.dtype != bool:
        raise InputError(f"beam_mask must be a boolean array of shape ({num_beams},), got {m.dtype} {m.shape}",
                         field="beam_mask")
    return m


# --------------------------------------------------------------------------------------------- kernels
@njit(**NJIT)
def _phi(x):
    """Standard normal CDF."""
    return 0.5 * (1.0 + math.erf(x / _SQRT2))


@njit(**NJIT)
def mixture_logp(z, zhat, prm):
    """``log`` of the beam mixture (PR eqs. 6.4–6.12) for range ``z`` and expected range ``zhat`` [m]."""
    zmax = prm[_P_RANGE]
    sigma = prm[_P_SIGMA]
    p = 0.0
    if z <= zmax:
        norm = _phi((zmax - zhat) / sigma) - _phi(-zhat / sigma)
        if norm > 0.0:
            d = (z - zhat) / sigma
            p += prm[_P_ZHIT] * math.exp(-0.5 * d * d) * _INV_SQRT_2PI / sigma / norm
    lam = prm[_P_LAMBDA]
    if zhat > 0.0 and z <= zhat:
        p += prm[_P_ZSHORT] * lam * math.exp(-lam * z) / (1.0 - math.exp(-lam * zhat))
    if z >= zmax:
        p += prm[_P_ZMAX]
    else:
        p += prm[_P_ZRAND] / zmax
    if p <= 0.0:
        return -np.inf
    return math.log(p)


@njit(**NJIT)
def beam_logp(z, zhat, prm):
    """``log p(z | ẑ)`` of one beam for the model in ``prm`` (0 = Blake–Zisserman, 1 = mixture)."""
    if prm[_P_MODEL] == 0.0:
        return bz_logp(z - zhat, prm[_P_INV_SIGMA2], prm[_P_C])
    return mixture_logp(z, zhat, prm)


@njit(**NJIT_PARALLEL)
def beam_loglik_fused(code, geom, prm, poses, z, cos_a, sin_a, out):
    """Fused ray casting + beam log-likelihood: ``out[i] = Σ_j log p(z_j | ẑ_ij)``; ``prange`` over poses.

    Parameters
    ----------
    code : uint8 (H+2, W+2)
        :func:`dyngrid.grid.raycast.ray_code` of the map.
    geom : float64 (4,)
        ``[origin_x, origin_y, resolution, max_range]``.
    prm : float64 (10,)
        Model parameters (:meth:`BeamModel.params`).
    poses : float64 (N, 3)
        Laser poses [m, m, rad].
    z, cos_a, sin_a : float64 (B',)
        Ranges [m] (clipped to max range) and bearing cosines/sines of the beams used.
    out : float64 (N,)
    """
    n = poses.shape[0]
    nb = z.shape[0]
    inv = 1.0 / geom[2]
    max_t = geom[3] * inv
    flat = code.ravel()
    stride = code.shape[1]
    # Blake-Zisserman: an expected range beyond z + bz_floor_distance gives exactly the floor, so the ray
    # stops there (same weights, shorter rays for particles whose map sees farther than the reading)
    lim = np.full(nb, max_t)
    if prm[_P_MODEL] == 0.0:
        cut = bz_floor_distance(prm[_P_INV_SIGMA2], prm[_P_C])
        for j in range(nb):
            lim[j] = min(max_t, (z[j] + cut) * inv)
    for i in prange(n):
        gx = (poses[i, 0] - geom[0]) * inv
        gy = (poses[i, 1] - geom[1]) * inv
        # one pose's ray parameters only (B' floats), never the N × B' matrix
        t = np.empty(nb)
        cells = np.empty(nb, np.uint64)
        cast_fan_exact(flat, stride, gx, gy, math.cos(poses[i, 2]), math.sin(poses[i, 2]), cos_a, sin_a, lim, t,
                       cells)
        acc = 0.0
        for j in range(nb):
            acc += beam_logp(z[j], _to_metres(t[j], max_t, geom), prm)
        out[i] = acc


@njit(**NJIT_PARALLEL)
def beam_loglik_from_expected(expected, z, mask, prm, out):
    """``out[i] = Σ_{j: mask[j]} log p(z_j | expected[i, j])`` for given expected ranges (N, B) [m]."""
    n = expected.shape[0]
    nb = z.shape[0]
    for i in prange(n):
        acc = 0.0
        for j in range(nb):
            if mask[j]:
                acc += beam_logp(z[j], expected[i, j], prm)
        out[i] = acc


# ----------------------------------------------------------------------------------------------- front
class ScanModel:
    """What the scan models on a :class:`dyngrid.grid.raycast.RayCaster` share: their checked config (of
    ``config_type``, with ``max_range_policy`` and ``max_beams``), the caster and its max range, and the
    beams of a scan they use."""

    config_type: type

    def __init__(self, config, raycaster):
        if not isinstance(config, self.config_type):
            raise OptionError(f"config must be a {self.config_type.__name__}, got {type(config).__name__}")
        self.config = config
        self.raycaster = raycaster
        self.max_range = float(raycaster.max_range)

    def select_beams(self, ranges, beam_mask=None) -> np.ndarray:
        """Indices of the beams used for a scan (mask, max-range policy, then even subsampling)."""
        z = check_ranges(ranges)
        keep = check_mask(beam_mask, z.shape[0]).copy()
        if self.config.max_range_policy == "skip":
            keep &= z < self.max_range
        cand = np.flatnonzero(keep)
        return cand[subsample_beams(cand.size, self.config.max_beams)]

    def _prepare(self, ranges, angles, beam_mask):
        """``(ranges capped at max range, angles, beams used)``, checked."""
        a = check_angles(angles)
        z = check_ranges(ranges, a.shape[0])
        sel = self.select_beams(z, beam_mask)
        return np.minimum(z, self.max_range), a, sel


class BeamModel(ScanModel):
    """Beam model on a :class:`dyngrid.grid.raycast.RayCaster` (its map, threshold and max range).

    Parameters
    ----------
    config : BeamModelConfig
    raycaster : dyngrid.grid.raycast.RayCaster
        The fused kernel always uses the exact ray casting (identical to Amanatides–Woo), whatever
        ``raycaster.method`` is; :meth:`expected_ranges` uses ``raycaster.method``.
    """

    config_type = BeamModelConfig

    def __init__(self, config: BeamModelConfig, raycaster):
        super().__init__(config, raycaster)
        self.params = self._params()

    def _params(self) -> np.ndarray:
        c = self.config
        prm = np.zeros(10, dtype=np.float64)
        prm[_P_MODEL] = 0.0 if c.robust == "bz" else 1.0
        prm[_P_INV_SIGMA2] = 1.0 / (c.sigma_hit * c.sigma_hit)
        prm[_P_C] = (c.d_c * c.d_c) / (c.sigma_hit * c.sigma_hit)
        prm[_P_SIGMA] = c.sigma_hit
        prm[_P_ZHIT], prm[_P_ZSHORT], prm[_P_ZMAX], prm[_P_ZRAND] = c.z_hit, c.z_short, c.z_max, c.z_rand
        prm[_P_LAMBDA] = c.lambda_short
        prm[_P_RANGE] = self.max_range
        return prm

    def log_likelihood(self, laser_poses, ranges, angles, beam_mask=None) -> np.ndarray:
        """Log-likelihood of one scan for every laser pose.

        Parameters
        ----------
        laser_poses : array_like (N, 3)
            Laser poses in the world [m, m, rad] (robot pose ⊕ laser offset).
        ranges : array_like (B,)
            Measured ranges [m]; ``>= max_range`` means no return.  NaN, inf or negative → InputError.
        angles : array_like (B,)
            Beam bearings in the laser frame [rad].
        beam_mask : bool array (B,), optional
            Beams allowed (default all).

        Returns
        -------
        ndarray (N,) float64
            ``Σ_j log p(z_j | ẑ_j(pose))`` over the selected beams (0 when none is selected).
        """
        p = check_poses(laser_poses)
        z, a, sel = self._prepare(ranges, angles, beam_mask)
        out = np.empty(p.shape[0], dtype=np.float64)
        rc = self.raycaster
        with threads_for(p.shape[0] * int(sel.size)):
            beam_loglik_fused(rc.code, rc.geom, self.params, p, np.ascontiguousarray(z[sel]),
                              np.cos(a[sel]), np.sin(a[sel]), out)
        return out

    def expected_ranges(self, laser_poses, angles) -> np.ndarray:
        """``(N, B)`` expected ranges [m] (the ray caster's ``cast``)."""
        return self.raycaster.cast(laser_poses, angles)

    def log_likelihood_from_expected(self, expected, ranges, beam_mask=None) -> np.ndarray:
        """Log-likelihood ``(N,)`` from expected ranges ``(N, B)`` [m], with the same beam selection."""
        e = np.ascontiguousarray(expected, dtype=np.float64)
        z = check_ranges(ranges)
        if e.ndim != 2 or e.shape[1] != z.shape[0]:
            raise InputError(f"expected ranges must have shape (N, {z.shape[0]}), got {e.shape}", field="expected")
        if not np.isfinite(e).all() or (e < 0).any():
            raise InputError("expected ranges must be finite and >= 0 [m]", field="expected")
        sel = self.select_beams(z, beam_mask)
        mask = np.zeros(z.shape[0], dtype=np.bool_)
        mask[sel] = True
        out = np.empty(e.shape[0], dtype=np.float64)
        beam_loglik_from_expected(np.minimum(e, self.max_range), np.minimum(z, self.max_range), mask,
                                  self.params, out)
        return out

"""The Blake–Zisserman robust function for range residuals.

For a residual ``d = z − ẑ`` [m] and ``s = d²/σ²``,

    −log p(d) = −log( exp(−s) + ε ),   ε = exp(−d_c²/σ²),

a Gaussian near zero that flattens to a uniform floor; the two terms are equal at the crossover ``|d| = d_c``
(Blake & Zisserman 1987, *Visual Reconstruction*, MIT Press; used as the beam likelihood by Tipaldi,
Meyer-Delius & Burgard, IJRR 2013, with ``d_c = 1 m``).  We evaluate it as a log-sum-exp,

    log p(d) = max(−s, −c) + log1p(exp(−|s − c|)),   c = d_c²/σ²,

which never underflows: far outliers give exactly the floor ``−c`` (plus ``log1p`` of a tiny number).
The density is unnormalised (it is a robust cost); sums over beams stay in log space.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from dyngrid.config import NJIT
from dyngrid.errors import OptionError


@njit(**NJIT)
def bz_logp(d, inv_sigma2, c):
    """``log(exp(−d²/σ²) + exp(−c))`` for residual ``d`` [m], ``inv_sigma2 = 1/σ²`` [1/m²], ``c = d_c²/σ²``."""
    s = d * d * inv_sigma2
    g = s - c
    if g > 0.0:
        g = -g
        base = -c
    else:
        base = -s
    # log1p(exp(g)) with g <= 0: below e^-40 = 4e-18 it is lost in any sum; below e^-20 = 2e-9 it equals
    # exp(g) up to exp(g)²/2 < 2e-18 (the log1p call is skipped)
    if g < -40.0:
        return base
    e = math.exp(g)
    if g < -20.0:
        return base + e
    return base + math.log1p(e)


@njit(**NJIT)
def bz_floor_distance(inv_sigma2, c):
    """The residual [m] beyond which :func:`bz_logp` returns exactly the floor ``−c``: ``|d| > σ·√(c + 40)``
    (its ``s − c > 40`` branch), with a relative margin of 1e-6 for rounding.

    A ray cast for a reading ``z`` can stop at ``z +`` this distance: every expected range beyond gives the
    same log-likelihood, bit for bit (the early termination of the fused beam kernels).
    """
    return math.sqrt((c + 40.0) / inv_sigma2) * (1.0 + 1e-6)


def bz_log_likelihood(residual, sigma: float, d_c: float = 1.0) -> np.ndarray:
    """Blake–Zisserman log-likelihood ``log(exp(−d²/σ²) + exp(−d_c²/σ²))`` of residuals [m] (numpy).

    Parameters
    ----------
    residual : array_like
        ``z − ẑ`` [m].
    sigma : float
        Scale σ [m] (> 0).
    d_c : float
        Crossover distance [m] (> 0), 1 m in Tipaldi et al. (2013).

    Returns
    -------
    ndarray
        ``log p(d)`` (≤ log 2, ≥ −d_c²/σ²); the negative is the robust cost.
    """
    check_bz(sigma, d_c)
    d = np.asarray(residual, dtype=np.float64)
    s = d * d / (sigma * sigma)
    c = (d_c * d_c) / (sigma * sigma)
    return np.logaddexp(-s, -c)


def check_bz(sigma: float, d_c: float) -> None:
    """Raise :class:`OptionError` unless ``sigma`` and ``d_c`` are positive finite numbers [m]."""
    if not (np.isfinite(sigma) and sigma > 0):
        raise OptionError(f"sigma_hit must be a positive number of metres, got {sigma!r}")
    if not (np.isfinite(d_c) and d_c > 0):
        raise OptionError(f"d_c (Blake–Zisserman crossover) must be a positive number of metres, got {d_c!r}")

"""Resampling for particle filters: O(N) low-variance (systematic) resampling and its relatives.

* :func:`systematic_resample` — the low-variance sampler of *Probabilistic Robotics* Table 4.4: one uniform
  offset ``u0 ∈ [0, 1)``, pointers ``(u0 + m)/N``, a single merge-like pass over the cumulative weights: O(N).
  (Nav2 AMCL's ``pf_update_resample`` searches the cumulative sum linearly for every new sample, O(N²).)
* :func:`stratified_resample` — one uniform per stratum ``[(m)/N, (m+1)/N)``, same single pass: O(N).
* :func:`multinomial_resample` — N independent draws by binary search: O(N log N), a reference only.

The index kernels take the uniforms explicitly so that they are pure; with the same uniforms they return
exactly the indexes of ``filterpy.monte_carlo`` (``systematic_resample``, ``stratified_resample``,
``multinomial_resample``), which the tests check.

:func:`neff` is the effective sample size ``1 / Σ w_i²`` (Liu 1996) of normalised weights and
:func:`should_resample` the usual rule "resample when N_eff < ratio·N" (ratio 0.5 by default, as GMapping).
"""

from __future__ import annotations

import numpy as np
from numba import njit

from dyngrid.config import NJIT
from dyngrid.errors import InputError, OptionError

#: Names accepted by :func:`resample_indexes`.
RESAMPLERS = ("systematic", "stratified", "multinomial")


# --------------------------------------------------------------------------------------------- kernels
@njit(**NJIT)
def _pointer_pass(weights: np.ndarray, positions_u: np.ndarray, single_offset: bool,
                  out: np.ndarray) -> None:
    """One O(N) pass: ``out[m]`` = first j with ``pos_m < cumsum[j]``, pos_m = ``(u + m)/N``.

    ``single_offset``: ``u = positions_u[0]`` for all m (systematic) or ``u = positions_u[m]`` (stratified).
    The cumulative sum is accumulated in order exactly as ``numpy.cumsum``; the last index is a guard
    against a total slightly below 1 from round-off.
    """
    n = weights.shape[0]
    m_out = out.shape[0]
    c = weights[0]
    j = 0
    for m in range(m_out):
        u = positions_u[0] if single_offset else positions_u[m]
        pos = (u + m) / m_out
        while pos >= c and j < n - 1:
            j += 1
            c += weights[j]
        out[m] = j


@njit(**NJIT)
def _multinomial_kernel(weights: np.ndarray, u: np.ndarray, out: np.ndarray) -> None:
    """``searchsorted(cumsum(w) with last = 1, u, side='left')`` for every uniform ``u``."""
    n = weights.shape[0]
    cs = np.empty(n)
    acc = 0.0
    for i in range(n):
        acc += weights[i]
        cs[i] = acc
    cs[n - 1] = 1.0
    for m in range(u.shape[0]):
        lo = 0
        hi = n
        x = u[m]
        while lo < hi:  # first index with cs[idx] >= x
            mid = (lo + hi) >> 1
            if cs[mid] < x:
                lo = mid + 1
            else:
                hi = mid
        out[m] = min(lo, n - 1)


@njit(**NJIT)
def _neff_kernel(weights: np.ndarray) -> float:
    s = 0.0
    s2 = 0.0
    for i in range(weights.shape[0]):
        s += weights[i]
        s2 += weights[i] * weights[i]
    if s2 <= 0.0:
        return 0.0
    return s * s / s2


# ------------------------------------------------------------------------------------------- fronts
def _weights(weights) -> np.ndarray:
    w = np.ascontiguousarray(weights, dtype=np.float64)
    if w.ndim != 1 or w.size == 0:
        raise InputError(f"weights must be a non-empty 1-D array, got shape {w.shape}", field="weights")
    if not np.all(np.isfinite(w)) or np.any(w < 0):
        raise InputError("weights must be finite and >= 0", field="weights")
    total = float(np.sum(w))
    if total <= 0.0:
        raise InputError("weights sum to zero", field="weights")
    if abs(total - 1.0) > 1e-9:
        w = w / total
    return w


def systematic_resample(weights, rng: np.random.Generator | None = None, *, u0: float | None = None,
                        n: int | None = None) -> np.ndarray:
    """Low-variance resampling (*Probabilistic Robotics* Table 4.4), O(N).

    Parameters
    ----------
    weights : (N,) array
        Non-negative weights (normalised here if they do not sum to 1 within 1e-9).
    rng : numpy.random.Generator, optional
        Draws the offset when ``u0`` is not given.
    u0 : float, optional
        The uniform offset in [0, 1) (the book's ``r`` times N).
    n : int, optional
        Number of indexes to draw (default N).

    Returns
    -------
    (n,) int64 indexes into ``weights``, non-decreasing.
    """
    w = _weights(weights)
    if u0 is None:
        if rng is None:
            raise OptionError("systematic_resample needs rng or u0")
        u0 = float(rng.random())
    if not (0.0 <= u0 < 1.0):
        raise OptionError(f"u0 must lie in [0, 1), got {u0!r}")
    out = np.empty(w.size if n is None else int(n), dtype=np.int64)
    _pointer_pass(w, np.array([u0], dtype=np.float64), True, out)
    return out


def stratified_resample(weights, rng: np.random.Generator | None = None, *, u=None) -> np.ndarray:
    """Stratified resampling: one uniform ``u[m]`` per stratum, O(N). Returns (N,) int64 indexes."""
    w = _weights(weights)
    if u is None:
        if rng is None:
            raise OptionError("stratified_resample needs rng or u")
        u = rng.random(w.size)
    u = np.ascontiguousarray(u, dtype=np.float64)
    if u.shape != w.shape:
        raise InputError(f"u must have shape {w.shape}, got {u.shape}", field="u")
    out = np.empty(w.size, dtype=np.int64)
    _pointer_pass(w, u, False, out)
    return out


def multinomial_resample(weights, rng: np.random.Generator | None = None, *, u=None) -> np.ndarray:
    """Multinomial resampling (N independent draws, binary search, O(N log N)). Returns (N,) int64."""
    w = _weights(weights)
    if u is None:
        if rng is None:
            raise OptionError("multinomial_resample needs rng or u")
        u = rng.random(w.size)
    u = np.ascontiguousarray(u, dtype=np.float64)
    out = np.empty(u.size, dtype=np.int64)
    _multinomial_kernel(w, u, out)
    return out


def resample_indexes(weights, rng: np.random.Generator, method: str = "systematic") -> np.ndarray:
    """Indexes of the particles to keep, by ``method`` in :data:`RESAMPLERS`."""
    if method == "systematic":
        return systematic_resample(weights, rng)
    if method == "stratified":
        return stratified_resample(weights, rng)
    if method == "multinomial":
        return multinomial_resample(weights, rng)
    raise OptionError(f"unknown resampler {method!r}; valid: {', '.join(RESAMPLERS)}")


def neff(weights) -> float:
    """Effective sample size ``(Σ w)² / Σ w²`` (= ``1/Σ w²`` for normalised weights), in [1, N]."""
    w = np.ascontiguousarray(weights, dtype=np.float64)
    if w.ndim != 1 or w.size == 0:
        raise InputError(f"weights must be a non-empty 1-D array, got shape {w.shape}", field="weights")
    return float(_neff_kernel(w))


def should_resample(weights, ratio: float = 0.5) -> bool:
    """True when ``N_eff < ratio · N`` (adaptive resampling; ratio 1 resamples always, 0 never)."""
    if not (0.0 <= ratio <= 1.0):
        raise OptionError(f"resample ratio must lie in [0, 1], got {ratio!r}")
    if ratio >= 1.0:  # "every step", whatever the round-off in N_eff of uniform weights
        return True
    w = np.asarray(weights)
    return neff(w) < ratio * w.size

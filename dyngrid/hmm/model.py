"""Two-state HMM algebra of one cell (free = 0, occupied = 1), in continuous time.

A cell's state is a continuous-time Markov chain with entry rate ``q_e`` (free → occupied) and exit rate
``q_x`` (occupied → free) [1/s].  Over an interval ``Δt`` without observations its transition matrix is
exact in closed form::

    λ  = exp(−(q_e + q_x)·Δt)          π = q_e / (q_e + q_x)
    P(Δt) = [[1 − π(1 − λ),  π(1 − λ)],
             [(1 − π)(1 − λ), π + (1 − π)λ]]
    p ← π + (p − π)·λ                  (belief p = P(occupied))

so the per-step probabilities of the discrete model (docs/algorithms.md §1) are ``a = π(1 − λ)`` (entry) and
``b = (1 − π)(1 − λ)`` (exit), with ``1 − a − b = λ``.  Observations: a *hit* (the cell holds a beam's end
point) or a *miss* (a beam crossed it), with ``P(hit | occ) = h_o`` and ``P(hit | free) = h_f``; the
correction is Bayes' rule.  Mixing: ``|p_{t+k} − π| ≤ |p_t − π|·|λ|^k``, so ``k(ε) = ⌈ln ε / ln |λ|⌉`` steps
of ``Δt``, or ``−ln ε / (q_e + q_x)`` seconds.

Functions come twice: scalar ``@njit`` kernels for other kernels (EM, the RBPF-HMM), and vectorized numpy
fronts that broadcast over cells.

References
----------
``docs/algorithms.md`` §1; L. Rabiner, "A tutorial on hidden Markov models", Proc. IEEE 1989
(forward filter); G. D. Tipaldi, D. Meyer-Delius, W. Burgard, "Lifelong localization in changing
environments", IJRR 2013.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from dyngrid.config import NJIT

#: Observation model defaults (docs/algorithms.md §1): P(hit | occupied), P(hit | free).
H_O = 0.9
H_F = 0.1


# ------------------------------------------------------------------------------------------ scalar kernels
@njit(**NJIT)
def predict_scalar(p: float, q_e: float, q_x: float, dt: float) -> float:
    """Belief P(occ) after ``dt`` [s] without observations: ``π + (p − π)·exp(−(q_e + q_x)·dt)``."""
    s = q_e + q_x
    if s <= 0.0 or dt <= 0.0:
        return p
    one_minus_lam = -math.expm1(-s * dt)
    return p + (q_e / s - p) * one_minus_lam


@njit(**NJIT)
def correct_scalar(p: float, hit: bool, h_o: float, h_f: float) -> float:
    """Bayes correction of P(occ) with one observation (hit: ``h_o``/``h_f``; miss: ``1 − h_o``/``1 − h_f``)."""
    if hit:
        lo = p * h_o
        lf = (1.0 - p) * h_f
    else:
        lo = p * (1.0 - h_o)
        lf = (1.0 - p) * (1.0 - h_f)
    z = lo + lf
    if z <= 0.0:
        return p
    return lo / z


@njit(**NJIT)
def filter_sequence(p0: float, q_e: float, q_x: float, t0: float, times, hits, h_o: float, h_f: float):
    """Forward filter of one cell: start with belief ``p0`` at ``t0``, then predict/correct at each
    observation ``(times[k], hits[k])``.  Returns the belief after the last observation."""
    p = p0
    t = t0
    for k in range(times.shape[0]):
        p = predict_scalar(p, q_e, q_x, times[k] - t)
        p = correct_scalar(p, hits[k] != 0, h_o, h_f)
        t = times[k]
    return p


# ---------------------------------------------------------------------------------------- vectorized fronts
def stationary(q_e, q_x, fallback=np.nan):
    """Stationary occupancy ``π = q_e / (q_e + q_x)``; ``fallback`` where both rates are 0 (a frozen cell)."""
    q_e = np.asarray(q_e, dtype=float)
    q_x = np.asarray(q_x, dtype=float)
    s = q_e + q_x
    with np.errstate(invalid="ignore", divide="ignore"):
        pi = np.where(s > 0, q_e / np.where(s > 0, s, 1.0), fallback)
    return pi if pi.ndim else float(pi)


def decay(q_e, q_x, dt):
    """``λ = exp(−(q_e + q_x)·Δt)``: the factor by which the distance to ``π`` shrinks over ``dt`` [s]."""
    return np.exp(-(np.asarray(q_e, dtype=float) + np.asarray(q_x, dtype=float)) * np.asarray(dt, dtype=float))


def step_probabilities(q_e, q_x, dt):
    """Discrete-time transition probabilities over one step of ``dt`` [s]: ``(a, b)`` = (P(f→o), P(o→f)),
    so that ``λ = 1 − a − b``."""
    q_e = np.asarray(q_e, dtype=float)
    q_x = np.asarray(q_x, dtype=float)
    s = q_e + q_x
    one_minus_lam = -np.expm1(-s * np.asarray(dt, dtype=float))
    with np.errstate(invalid="ignore", divide="ignore"):
        a = np.where(s > 0, q_e / np.where(s > 0, s, 1.0) * one_minus_lam, 0.0)
        b = np.where(s > 0, q_x / np.where(s > 0, s, 1.0) * one_minus_lam, 0.0)
    return a, b


def predict(p, q_e, q_x, dt):
    """Closed-form prediction of beliefs ``p`` over ``dt`` [s] (broadcasting): ``π + (p − π)·λ``.

    ``dt`` must be >= 0 (the chain is not run backwards); frozen cells (both rates 0) keep ``p``.
    """
    p = np.asarray(p, dtype=float)
    dt = np.asarray(dt, dtype=float)
    if np.any(dt < 0):
        raise ValueError("predict needs dt >= 0")
    q_e = np.asarray(q_e, dtype=float)
    q_x = np.asarray(q_x, dtype=float)
    s = q_e + q_x
    one_minus_lam = -np.expm1(-s * dt)
    with np.errstate(invalid="ignore", divide="ignore"):
        pi = np.where(s > 0, q_e / np.where(s > 0, s, 1.0), p)
    out = p + (pi - p) * one_minus_lam
    return out if out.ndim else float(out)


def correct(p, hit, h_o: float = H_O, h_f: float = H_F):
    """Bayes correction of beliefs ``p`` with hit (True) / miss (False) observations (broadcasting)."""
    p = np.asarray(p, dtype=float)
    hit = np.asarray(hit, dtype=bool)
    lo = p * np.where(hit, h_o, 1.0 - h_o)
    lf = (1.0 - p) * np.where(hit, h_f, 1.0 - h_f)
    out = lo / (lo + lf)
    return out if out.ndim else float(out)


def mixing_steps(q_e, q_x, dt, eps: float = 0.01):
    """Mixing time in steps of ``dt`` [s]: ``k(ε) = ⌈ln ε / ln |λ|⌉`` with ``λ = exp(−(q_e + q_x)·dt)``.

    ``inf`` for frozen cells (λ = 1); 0 where λ = 0.
    """
    if not (0.0 < eps < 1.0):
        raise ValueError("eps must lie in (0, 1)")
    s_dt = (np.asarray(q_e, dtype=float) + np.asarray(q_x, dtype=float)) * np.asarray(dt, dtype=float)
    with np.errstate(divide="ignore"):
        k = np.where(s_dt > 0, np.ceil(-np.log(eps) / np.where(s_dt > 0, s_dt, 1.0) - 1e-12), np.inf)
    return k if k.ndim else float(k)


def mixing_time(q_e, q_x, eps: float = 0.01):
    """Mixing time [s]: ``t(ε) = −ln ε / (q_e + q_x)``, the time after which ``|p − π|`` has shrunk by ``ε``."""
    if not (0.0 < eps < 1.0):
        raise ValueError("eps must lie in (0, 1)")
    s = np.asarray(q_e, dtype=float) + np.asarray(q_x, dtype=float)
    with np.errstate(divide="ignore"):
        t = np.where(s > 0, -np.log(eps) / np.where(s > 0, s, 1.0), np.inf)
    return t if t.ndim else float(t)


def rates_from_steps(a, b, dt):
    """Inverse of :func:`step_probabilities`: continuous rates from per-step ``a``, ``b`` over ``dt`` [s]
    (needs ``a + b < 1``, i.e. ``λ > 0``)."""
    a = np.asarray(a, dtype=float)
    b = np.asarray(b, dtype=float)
    lam = 1.0 - a - b
    if np.any(lam <= 0):
        raise ValueError("need a + b < 1 (a positive λ) for an embedding continuous-time chain")
    s = -np.log(lam) / float(dt)
    with np.errstate(invalid="ignore", divide="ignore"):
        pi = np.where(a + b > 0, a / np.where(a + b > 0, a + b, 1.0), 0.0)
    return pi * s, (1.0 - pi) * s

"""Slow, obviously correct references for the per-cell HMM (plain numpy + scipy's matrix exponential).

* ``naive_predict``: repeated multiplication by the one-step transition matrix ``expm(Q·dt)``.
* ``naive_estep``: forward–backward with ``expm(Q·Δ)`` per interval, and the endpoint-conditioned path
  statistics from Van Loan's block-matrix exponential (Hobolth & Jensen 2011, sec. 3.3):
  ``expm([[Q, B], [0, Q]]·Δ)[:2, 2:] = ∫₀^Δ e^{Qu} B e^{Q(Δ−u)} du``.
* ``simulate_ctmc``: exact simulation of the two-state chain and of the hit/miss channel.
"""

from __future__ import annotations

import numpy as np
from scipy.linalg import expm


def generator(q_e, q_x):
    return np.array([[-q_e, q_e], [q_x, -q_x]], dtype=float)


def naive_predict(p, q_e, q_x, dt, n_steps):
    """Belief after ``n_steps`` steps of ``dt`` [s] by matrix products."""
    P = expm(generator(q_e, q_x) * dt)
    v = np.array([1.0 - p, p])
    for _ in range(n_steps):
        v = v @ P
    return v[1]


def emission(hit, h_o, h_f):
    return np.array([h_f, h_o]) if hit else np.array([1.0 - h_f, 1.0 - h_o])


def naive_estep(times, hits, q_e, q_x, p0, h_o, h_f):
    """(loglik, N01, N10, T0, T1, gamma_1(occ), Σγ(occ), Σγ(occ)·hit, Σγ(free)·hit) by plain
    forward–backward and Van Loan integrals."""
    Q = generator(q_e, q_x)
    K = len(times)
    f = np.zeros((K, 2))
    c = np.zeros(K)
    prior = np.array([1.0 - p0, p0])
    for k in range(K):
        if k > 0:
            prior = f[k - 1] @ expm(Q * (times[k] - times[k - 1]))
        v = prior * emission(hits[k], h_o, h_f)
        c[k] = v.sum()
        f[k] = v / c[k]
    g = np.ones((K, 2))
    for k in range(K - 2, -1, -1):
        P = expm(Q * (times[k + 1] - times[k]))
        g[k] = P @ (emission(hits[k + 1], h_o, h_f) * g[k + 1]) / c[k + 1]
    gam = f * g
    gam /= gam.sum(axis=1, keepdims=True)
    hit = np.asarray(hits, bool)
    gsums = (gam[:, 1].sum(), gam[hit, 1].sum(), gam[hit, 0].sum())
    gamma1 = gam[0]
    N01 = N10 = T0 = T1 = 0.0
    for k in range(K - 1):
        dt = times[k + 1] - times[k]
        P = expm(Q * dt)
        xi = f[k][:, None] * P * (emission(hits[k + 1], h_o, h_f) * g[k + 1])[None, :] / c[k + 1]
        xi /= xi.sum()

        def integral(B):
            big = np.zeros((4, 4))
            big[:2, :2] = Q
            big[2:, 2:] = Q
            big[:2, 2:] = B
            return expm(big * dt)[:2, 2:]

        E00 = np.array([[1.0, 0.0], [0.0, 0.0]])
        E11 = np.array([[0.0, 0.0], [0.0, 1.0]])
        E01 = np.array([[0.0, 1.0], [0.0, 0.0]])
        E10 = np.array([[0.0, 0.0], [1.0, 0.0]])
        T0 += np.sum(xi * integral(E00) / P)
        T1 += np.sum(xi * integral(E11) / P)
        N01 += np.sum(xi * q_e * integral(E01) / P)
        N10 += np.sum(xi * q_x * integral(E10) / P)
    return (float(np.log(c).sum()), N01, N10, T0, T1, float(gamma1[1])) + tuple(float(v) for v in gsums)


def simulate_ctmc(rng, q_e, q_x, times, h_o, h_f, p_start=None):
    """States (0/1) at ``times`` (sorted) of the chain started from its stationary law, and hit/miss draws."""
    pi = q_e / (q_e + q_x)
    state = int(rng.random() < (pi if p_start is None else p_start))
    t = times[0]
    states = np.empty(len(times), np.uint8)
    next_jump = t + rng.exponential(1.0 / (q_e if state == 0 else q_x))
    for k, tk in enumerate(times):
        while next_jump <= tk:
            state = 1 - state
            next_jump += rng.exponential(1.0 / (q_e if state == 0 else q_x))
        states[k] = state
    p_hit = np.where(states == 1, h_o, h_f)
    hits = (rng.random(len(times)) < p_hit).astype(np.uint8)
    return states, hits

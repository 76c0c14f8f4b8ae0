"""Learning each cell's entry and exit rates from its hit/miss sequence: counting and exact Baum–Welch EM.

**EM (exact, continuous time).**  A cell is a two-state continuous-time Markov chain observed through the
hit/miss channel at irregular times ``t_1 < … < t_K``.  The E-step is the scaled forward–backward recursion
(Rabiner 1989) with the exact transition matrix ``P(Δ_k)`` of each interval; from the pairwise posteriors
``ξ_k(i, j)`` it takes the expected *sufficient statistics of the continuous path*: the time spent free
``T_0`` and occupied ``T_1`` and the numbers of entries ``N_01`` and exits ``N_10``.  Given the end states of
an interval these are closed-form integrals of ``P`` (Hobolth & Jensen 2011, eqs. 2.5–2.6; for two states
every ``P_xy(u) = π_y + (δ_xy − π_y)·e^{−su}``)::

    E[T_m  | i, j] · P_ij = ∫₀^Δ P_im(u) P_mj(Δ−u) du
    E[N_mn | i, j] · P_ij = q_mn ∫₀^Δ P_im(u) P_nj(Δ−u) du

The M-step is the CTMC maximum a posteriori estimate with Gamma(α + 1, β) priors on both rates
(``α = prior_rate·prior_time`` pseudo-transitions over ``β = prior_time`` pseudo-seconds)::

    q_e = (E[N_01] + α) / (E[T_0] + β)        q_x = (E[N_10] + α) / (E[T_1] + β)

and the initial belief is ``γ_1(occ)``.  Each iteration cannot decrease
``log p(z | q) + α (log q_e + log q_x) − β (q_e + q_x)`` (tested).  Cells run their own EM loop until the
objective rises by less than ``tol`` nats per iteration (``numba.prange`` over cells, in random order
for load balance).

**Counting (fast).**  Per session, a cell's hits and misses give a thresholded state (occupied when their
log-likelihood ratio under ``h_o``/``h_f`` is positive) at the mean time of its observations; between
consecutive observed sessions the time counts for the state, a change counts one transition and splits the
gap in half.  The same pseudo-counts apply.  It cannot see changes within a session, so it agrees with EM
where the place changes slowly compared to a session (the hourly parking-lot day).

Cells never observed keep the static prior (``unobserved_occupancy``, ``unobserved_rate``).

References
----------
L. Rabiner, "A tutorial on hidden Markov models and selected applications in speech recognition", 1989.
A. Hobolth, J. L. Jensen, "Summary statistics for endpoint-conditioned continuous-time Markov chains",
J. Appl. Probab. 48(4), 2011.  ``docs/algorithms.md`` §2.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numba import njit, prange

from dyngrid.config import NJIT, NJIT_PARALLEL
from dyngrid.errors import OptionError
from dyngrid.hmm.model import H_F, H_O, correct_scalar, filter_sequence, predict, predict_scalar, stationary

METHODS = ("em", "count")


@dataclass(frozen=True)
class LearnOptions:
    """Options of rate learning.

    Parameters
    ----------
    method : {"em", "count"}
    h_o, h_f : float
        P(hit | occupied), P(hit | free).
    prior_rate : float
        Prior mean of both rates [1/s] (default one change per day: a cell counts as dynamic only when
        the data show it changing).
    prior_time : float
        Strength of the prior: pseudo-seconds ``β`` [s] (``α = prior_rate · prior_time`` pseudo-transitions).
        A cell occupied for ``T`` seconds of data learns stationary occupancy ≈ ``1 − β/T``.
    unobserved_occupancy : float or None
        Belief of never-observed cells (``None``: the static map's value where it has one, else 0.5).
    unobserved_rate : float
        Total rate ``q_e + q_x`` [1/s] of never-observed cells (default 0: static).
    max_iter, tol : int, float
        EM stopping rule per cell: an iteration that raises the objective by less than ``tol`` nats.
    learn_observation : bool
        EM only: also learn each cell's own ``P(hit | occ)``, ``P(hit | free)`` (Baum–Welch emission update)
        with Beta priors of ``observation_prior`` pseudo-observations centred on ``h_o``, ``h_f``.  Cells a
        car or a wall only partly covers return hits on some beams and misses on others while occupied; with
        the shared 0.9/0.1 model EM explains that as rapid switching.
    """

    method: str = "em"
    h_o: float = H_O
    h_f: float = H_F
    prior_rate: float = 1.0 / 86400.0
    prior_time: float = 60.0
    unobserved_occupancy: float | None = None
    unobserved_rate: float = 0.0
    max_iter: int = 500
    tol: float = 1e-3
    learn_observation: bool = False
    observation_prior: float = 20.0

    def __post_init__(self):
        if self.method not in METHODS:
            raise OptionError(f"unknown learning method {self.method!r}; use one of {', '.join(METHODS)}")
        if not (0.0 < self.h_f < self.h_o < 1.0):
            raise OptionError(f"need 0 < h_f < h_o < 1, got h_o={self.h_o}, h_f={self.h_f}")
        if not (self.prior_rate > 0 and self.prior_time > 0):
            raise OptionError("prior_rate and prior_time must be positive")
        if self.unobserved_occupancy is not None and not (0.0 <= self.unobserved_occupancy <= 1.0):
            raise OptionError("unobserved_occupancy must lie in [0, 1]")
        if not self.unobserved_rate >= 0:
            raise OptionError("unobserved_rate must be >= 0")
        if not self.observation_prior > 0:
            raise OptionError("observation_prior must be positive")
        if self.max_iter < 1 or not self.tol > 0:
            raise OptionError("need max_iter >= 1 and tol > 0")


@dataclass
class LearnResult:
    """Per-cell learned parameters, flat ``(C,)`` arrays (NaN-free; unobserved cells carry the prior).

    ``transitions``: the state changes the learner found in each cell's data, ``N_01 + N_10`` (counting: whole
    changes between sessions; EM: their expectation under the learned parameters); 0 for unobserved cells.
    """

    entry_rate: np.ndarray
    exit_rate: np.ndarray
    initial: np.ndarray
    occupancy: np.ndarray
    observed: np.ndarray
    loglik: np.ndarray
    iterations: np.ndarray
    last_time: float
    hit_occupied: np.ndarray | None = None
    hit_free: np.ndarray | None = None
    transitions: np.ndarray | None = None


# -------------------------------------------------------------------------------------------- EM kernels
@njit(**NJIT)
def em_estep(times, hits, q_e, q_x, p0, h_o, h_f, fbuf, obuf):
    """One E-step on one cell: forward–backward with exact interval transitions.

    Returns ``(loglik, N01, N10, T0, T1, gamma1_occ, G_occ, G_occ_hit, G_free_hit)``: the last three are the
    expected numbers of observations made in the occupied state, of hits among them, and of hits made in
    the free state (Σ_k γ_k(occ), Σ_k γ_k(occ)·hit_k, Σ_k γ_k(free)·hit_k), for learning the observation
    model.  Scratch (len ≥ K): ``fbuf`` receives the filtered P(occ), ``obuf[k]`` the value ``1 − λ`` of the
    interval ending at observation ``k``.
    """
    K = times.shape[0]
    s = q_e + q_x
    pi1 = q_e / s
    # ---------------- forward (scaled): f_k = P(occ | z_1..k)
    loglik = 0.0
    p = p0
    for k in range(K):
        if k > 0:
            om = -math.expm1(-s * (times[k] - times[k - 1]))
            obuf[k] = om
            p = p + (pi1 - p) * om
        if hits[k]:
            lo = p * h_o
            lf = (1.0 - p) * h_f
        else:
            lo = p * (1.0 - h_o)
            lf = (1.0 - p) * (1.0 - h_f)
        c = lo + lf
        loglik += math.log(c)
        p = lo / c
        fbuf[k] = p
    # ---------------- backward with expected path statistics
    pi0 = 1.0 - pi1
    n01 = 0.0
    n10 = 0.0
    t0 = 0.0
    g0 = 1.0
    g1 = 1.0
    g_occ = fbuf[K - 1]
    g_occ_hit = fbuf[K - 1] if hits[K - 1] else 0.0
    g_free_hit = (1.0 - fbuf[K - 1]) if hits[K - 1] else 0.0
    for k in range(K - 2, -1, -1):
        dt = times[k + 1] - times[k]
        om = obuf[k + 1]
        lam = 1.0 - om
        e1 = om / s
        edt = dt * lam
        if hits[k + 1]:
            eo, ef = h_o, h_f
        else:
            eo, ef = 1.0 - h_o, 1.0 - h_f
        f1 = fbuf[k]
        f0 = 1.0 - f1
        p00 = pi0 + pi1 * lam
        p01 = pi1 * om
        p10 = pi0 * om
        p11 = pi1 + pi0 * lam
        # w(i, j) = f_k(i)·a_j with a_j = e_{k+1}(j)·g_{k+1}(j) is ξ(i, j) / P_ij up to the normalizer z.
        # The sums Σ_ij w(i, j)·∫P_im P_nj of the path statistics factor into sums over i and over j
        # (with B_xy = δ_xy − π_y): Σ_i f_i B_i0 = f0 − π0, Σ_i f_i B_i1 = f1 − π1,
        # Σ_j a_j π_j = A, Σ_j a_j B_0j = π1 (a0 − a1), Σ_j a_j B_1j = π0 (a1 − a0).
        a0 = ef * g0
        a1 = eo * g1
        z = f0 * (a0 * p00 + a1 * p01) + f1 * (a0 * p10 + a1 * p11)
        A = a0 * pi0 + a1 * pi1
        ab0 = pi1 * (a0 - a1)
        ab1 = pi0 * (a1 - a0)
        fb0 = f0 - pi0
        fb1 = f1 - pi1
        tf = (pi0 * dt * A + pi0 * e1 * ab0 + e1 * fb0 * A + edt * fb0 * ab0) / z
        ne = (pi0 * dt * A + pi0 * e1 * ab1 + e1 * fb0 * A + edt * fb0 * ab1) / z
        nx = (pi1 * dt * A + pi1 * e1 * ab0 + e1 * fb1 * A + edt * fb1 * ab0) / z
        if tf < 0.0:
            tf = 0.0
        elif tf > dt:
            tf = dt
        t0 += tf
        n01 += q_e * ne
        n10 += q_x * nx
        # g_k(i) ∝ Σ_j P_ij e_{k+1}(j) g_{k+1}(j)
        ng0 = p00 * a0 + p01 * a1
        ng1 = p10 * a0 + p11 * a1
        tot = ng0 + ng1
        g0 = ng0 / tot
        g1 = ng1 / tot
        gk = f1 * g1 / (f1 * g1 + f0 * g0)
        g_occ += gk
        if hits[k]:
            g_occ_hit += gk
            g_free_hit += 1.0 - gk
    t1 = (times[K - 1] - times[0]) - t0
    if t1 < 0.0:
        t1 = 0.0
    # γ_1 ∝ f_1 ⊙ g_1, with f_1 the filtered belief at the first observation
    f1 = fbuf[0]
    gam = f1 * g1 / (f1 * g1 + (1.0 - f1) * g0)
    return loglik, n01, n10, t0, t1, gam, g_occ, g_occ_hit, g_free_hit


@njit(**NJIT)
def _objective(ll, q_e, q_x, h_o, h_f, alpha, beta, kappa, h_o0, h_f0):
    """Log-likelihood + log Gamma priors of the rates (+ log Beta priors of the observation model)."""
    obj = ll + alpha * (math.log(q_e) + math.log(q_x)) - beta * (q_e + q_x)
    if kappa > 0.0:
        obj += kappa * (h_o0 * math.log(h_o) + (1.0 - h_o0) * math.log(1.0 - h_o))
        obj += kappa * (h_f0 * math.log(h_f) + (1.0 - h_f0) * math.log(1.0 - h_f))
    return obj


@njit(**NJIT)
def em_cell(times, hits, q_e, q_x, p0, h_o, h_f, alpha, beta, max_iter, tol, fbuf, obuf, kappa=0.0):
    """EM for one cell from ``(q_e, q_x, p0)``.

    With ``kappa > 0`` the cell's own observation model is learned too, with Beta priors of ``kappa``
    pseudo-observations centred on the given ``h_o``, ``h_f`` (``h_o`` kept ≥ ``h_f`` + 0.1 so the states keep
    their meaning).  Stops when an iteration raises the objective by less than ``tol`` nats.

    Returns ``(q_e, q_x, p0, h_o, h_f, p_last, objective, iterations, transitions)``; ``transitions`` is
    ``E[N_01] + E[N_10]`` under the returned parameters.
    """
    h_o0 = h_o
    h_f0 = h_f
    it = 0
    prev = -np.inf
    K = times.shape[0]
    converged = False
    n_trans = 0.0
    for it in range(1, max_iter + 1):
        ll, n01, n10, t0, t1, gam, g_occ, g_oh, g_fh = em_estep(times, hits, q_e, q_x, p0, h_o, h_f, fbuf,
                                                                 obuf)
        obj = _objective(ll, q_e, q_x, h_o, h_f, alpha, beta, kappa, h_o0, h_f0)
        n_trans = n01 + n10
        if obj - prev < tol:
            converged = True
            break
        prev = obj
        q_e = (n01 + alpha) / (t0 + beta)
        q_x = (n10 + alpha) / (t1 + beta)
        p0 = min(max(gam, 1e-12), 1.0 - 1e-12)
        if kappa > 0.0:
            ho = (g_oh + kappa * h_o0) / (g_occ + kappa)
            hf = (g_fh + kappa * h_f0) / ((K - g_occ) + kappa)
            hf = min(max(hf, 1e-3), 0.889)
            ho = min(max(ho, hf + 0.1), 0.999)
            h_o = ho
            h_f = hf
    if not converged:
        # max_iter reached: evaluate the last update
        ll, n01, n10 = em_estep(times, hits, q_e, q_x, p0, h_o, h_f, fbuf, obuf)[:3]
        obj = _objective(ll, q_e, q_x, h_o, h_f, alpha, beta, kappa, h_o0, h_f0)
        n_trans = n01 + n10
    # on a normal stop the parameters are those of the last E-step (the one that showed convergence)
    return q_e, q_x, p0, h_o, h_f, fbuf[K - 1], obj, it, n_trans


@njit(**NJIT_PARALLEL)
def _em_cells(cell_ids, offsets, rec_scan, rec_hit, scan_times, q_e0, q_x0, p00, h_o, h_f, alpha, beta,
              max_iter, tol, kappa, out_qe, out_qx, out_p0, out_ho, out_hf, out_plast, out_ll, out_it, out_n):
    for j in prange(cell_ids.shape[0]):
        c = cell_ids[j]
        lo = offsets[c]
        hi = offsets[c + 1]
        K = hi - lo
        times = np.empty(K, dtype=np.float64)
        for k in range(K):
            times[k] = scan_times[rec_scan[lo + k]]
        fbuf = np.empty(K, dtype=np.float64)
        obuf = np.empty(K, dtype=np.float64)
        qe, qx, p0, ho, hf, pl, ll, it, n = em_cell(times, rec_hit[lo:hi], q_e0[j], q_x0[j], p00[j], h_o, h_f,
                                                 alpha, beta, max_iter, tol, fbuf, obuf, kappa)
        out_qe[j] = qe
        out_qx[j] = qx
        out_p0[j] = p0
        out_ho[j] = ho
        out_hf[j] = hf
        out_plast[j] = pl
        out_ll[j] = ll
        out_it[j] = it
        out_n[j] = n


# ----------------------------------------------------------------------------------------- count kernel
@njit(inline="always", **NJIT)
def session_run(k, hi, rec_scan, rec_hit, scan_times, scan_session, llr_hit, llr_miss):
    """From record ``k`` of a cell's records (in time order, ending before ``hi``): the end of the run of
    records of ``k``'s session, the log-likelihood ratio occupied : free of their hits and misses, and their
    mean time [s]."""
    sess = scan_session[rec_scan[k]]
    llr = 0.0
    tsum = 0.0
    n = 0
    while k < hi and scan_session[rec_scan[k]] == sess:
        llr += llr_hit if rec_hit[k] else llr_miss
        tsum += scan_times[rec_scan[k]]
        n += 1
        k += 1
    return k, llr, tsum / n


@njit(**NJIT_PARALLEL)
def _count_cells(cell_ids, offsets, rec_scan, rec_hit, scan_times, scan_session, llr_hit, llr_miss,
                 alpha, beta, out_qe, out_qx, out_first, out_n):
    for j in prange(cell_ids.shape[0]):
        c = cell_ids[j]
        lo = offsets[c]
        hi = offsets[c + 1]
        n01 = 0.0
        n10 = 0.0
        t0 = 0.0
        t1 = 0.0
        prev_state = -1
        prev_t = 0.0
        first = -1
        k = lo
        while k < hi:
            k, llr, tm = session_run(k, hi, rec_scan, rec_hit, scan_times, scan_session, llr_hit, llr_miss)
            state = 1 if llr > 0.0 else 0
            if prev_state < 0:
                first = state
            else:
                gap = tm - prev_t
                if state == prev_state:
                    if state == 1:
                        t1 += gap
                    else:
                        t0 += gap
                else:
                    if prev_state == 0:
                        n01 += 1.0
                    else:
                        n10 += 1.0
                    t0 += 0.5 * gap
                    t1 += 0.5 * gap
            prev_state = state
            prev_t = tm
        out_qe[j] = (n01 + alpha) / (t0 + beta)
        out_qx[j] = (n10 + alpha) / (t1 + beta)
        out_first[j] = first
        out_n[j] = n01 + n10


@njit(**NJIT)
def _forward_to(lo, hi, rec_scan, rec_hit, scan_times, q_e, q_x, p, h_o, h_f, t_stop):
    """Forward filter of one cell's records ``lo:hi`` (predict in closed form, correct with each hit or miss)
    from belief ``p`` at the first record, over the records not after ``t_stop``, then predicted to ``t_stop``.
    Returns ``(belief at t_stop, index of the first record after t_stop)``."""
    t = scan_times[rec_scan[lo]]
    k = lo
    while k < hi and scan_times[rec_scan[k]] <= t_stop:
        tk = scan_times[rec_scan[k]]
        p = correct_scalar(predict_scalar(p, q_e, q_x, tk - t), rec_hit[k] != 0, h_o, h_f)
        t = tk
        k += 1
    return predict_scalar(p, q_e, q_x, t_stop - t), k


@njit(**NJIT_PARALLEL)
def _filter_cells(cell_ids, offsets, rec_scan, rec_hit, scan_times, q_e, q_x, p0, h_o, h_f, t_end, out):
    """Belief of each cell at ``t_end`` (no record after it): forward filter over its records, then the
    closed-form prediction.  ``q_e, q_x, p0, h_o, h_f``: per-cell arrays."""
    for j in prange(cell_ids.shape[0]):
        c = cell_ids[j]
        out[j] = _forward_to(offsets[c], offsets[c + 1], rec_scan, rec_hit, scan_times, q_e[j], q_x[j], p0[j],
                             h_o[j], h_f[j], t_end)[0]


@njit(**NJIT_PARALLEL)
def _smooth_cells(cell_ids, offsets, rec_scan, rec_hit, scan_times, q_e, q_x, p0, h_o, h_f, t_query, out):
    """P(occ at ``t_query`` | all records of the cell): forward filter up to ``t_query``, backward message of
    the records after it (Rabiner 1989, eq. 27: γ ∝ α·β), joined at ``t_query``.  ``p0``: the belief before
    the first record; per-cell arrays like :func:`_filter_cells`."""
    for j in prange(cell_ids.shape[0]):
        c = cell_ids[j]
        lo = offsets[c]
        hi = offsets[c + 1]
        s = q_e[j] + q_x[j]
        pi1 = q_e[j] / s if s > 0.0 else p0[j]
        # ---- forward: filtered belief at the last record not after t_query, predicted to t_query
        p, k = _forward_to(lo, hi, rec_scan, rec_hit, scan_times, q_e[j], q_x[j], p0[j], h_o[j], h_f[j], t_query)
        if k == hi:
            out[j] = p
            continue
        # ---- backward: g(i) ∝ P(records after t_query | state i at t_query), from the last record down
        g0 = 1.0
        g1 = 1.0
        for m in range(hi - 1, k - 1, -1):
            if rec_hit[m]:
                a0 = h_f[j] * g0
                a1 = h_o[j] * g1
            else:
                a0 = (1.0 - h_f[j]) * g0
                a1 = (1.0 - h_o[j]) * g1
            t_prev = scan_times[rec_scan[m - 1]] if m > k else t_query
            dt = scan_times[rec_scan[m]] - t_prev
            om = -math.expm1(-s * dt) if (s > 0.0 and dt > 0.0) else 0.0
            lam = 1.0 - om
            # P_ij(dt) = π_j + (δ_ij − π_j)·λ
            ng0 = ((1.0 - pi1) + pi1 * lam) * a0 + pi1 * om * a1
            ng1 = (1.0 - pi1) * om * a0 + (pi1 + (1.0 - pi1) * lam) * a1
            tot = ng0 + ng1
            g0 = ng0 / tot
            g1 = ng1 / tot
        out[j] = p * g1 / (p * g1 + (1.0 - p) * g0)


# ------------------------------------------------------------------------------------------------ front
def learn_rates(obs, options: LearnOptions | None = None, prior_occupancy=None) -> LearnResult:
    """Learn ``(q_e, q_x)`` of every observed cell; unobserved cells get the static prior.

    Parameters
    ----------
    obs : CellObservations
    options : LearnOptions
    prior_occupancy : (H, W) array, optional
        Belief of never-observed cells where ``options.unobserved_occupancy`` is None (NaN → 0.5); usually the
        static map.

    Returns
    -------
    LearnResult
        Flat per-cell arrays; ``occupancy`` is the belief at the end of the data (``last_time``).
    """
    opt = options or LearnOptions()
    n_cells = obs.geometry.num_cells
    counts = np.diff(obs.cell_offsets)
    cell_ids = np.nonzero(counts > 0)[0].astype(np.int64)
    # busy cells cluster along the robot's route: a fixed shuffle balances the threads' chunks
    cell_ids = cell_ids[np.random.default_rng(0).permutation(cell_ids.size)]
    alpha = opt.prior_rate * opt.prior_time
    beta = opt.prior_time
    last_time = obs.last_time
    n = cell_ids.size
    qe = np.empty(n)
    qx = np.empty(n)
    first = np.empty(n, dtype=np.int64)
    args = (cell_ids, obs.cell_offsets, obs.scan, obs.hit, obs.scan_times)
    llr_hit = math.log(opt.h_o / opt.h_f)
    llr_miss = math.log((1.0 - opt.h_o) / (1.0 - opt.h_f))
    trans = np.empty(n)
    _count_cells(*args, obs.scan_session, llr_hit, llr_miss, alpha, beta, qe, qx, first, trans)
    loglik = np.full(n, np.nan)
    iters = np.zeros(n, dtype=np.int64)
    ho = np.full(n, opt.h_o)
    hf = np.full(n, opt.h_f)
    if opt.method == "em":
        p0 = np.where(first == 1, 0.9, 0.1)
        out = [np.empty(n) for _ in range(7)]
        kappa = float(opt.observation_prior) if opt.learn_observation else 0.0
        _em_cells(*args, qe.copy(), qx.copy(), p0, opt.h_o, opt.h_f, alpha, beta, int(opt.max_iter),
                  float(opt.tol), kappa, *out, iters, trans)
        qe, qx, p_init, ho, hf, _, loglik = out
    else:
        p_init = stationary(qe, qx)
    occ = np.empty(n)
    _filter_cells(*args, qe, qx, p_init, ho, hf, last_time, occ)

    # ---- assemble the full grid; never-observed cells keep the static prior
    if opt.unobserved_occupancy is not None:
        pu = np.full(n_cells, float(opt.unobserved_occupancy))
    elif prior_occupancy is not None:
        pu = np.asarray(prior_occupancy, dtype=float).reshape(-1)
        if pu.size != n_cells:
            raise OptionError(f"prior_occupancy has {pu.size} cells, the grid {n_cells}")
        pu = np.where(np.isfinite(pu), pu, 0.5)
    else:
        pu = np.full(n_cells, 0.5)
    entry = pu * opt.unobserved_rate
    exit_ = (1.0 - pu) * opt.unobserved_rate
    initial = pu.copy()
    occupancy = pu.copy()
    ll_full = np.full(n_cells, np.nan)
    it_full = np.zeros(n_cells, dtype=np.int64)
    entry[cell_ids] = qe
    exit_[cell_ids] = qx
    initial[cell_ids] = p_init
    occupancy[cell_ids] = occ
    ll_full[cell_ids] = loglik
    it_full[cell_ids] = iters
    ho_full = np.full(n_cells, opt.h_o)
    hf_full = np.full(n_cells, opt.h_f)
    ho_full[cell_ids] = ho
    hf_full[cell_ids] = hf
    trans_full = np.zeros(n_cells)
    trans_full[cell_ids] = trans
    return LearnResult(entry, exit_, initial, occupancy, counts.astype(np.int64), ll_full, it_full, last_time,
                       ho_full, hf_full, trans_full)


def belief_at(obs, result: LearnResult, t_end: float, unseen: float | None = None) -> np.ndarray:
    """Belief ``P(occupied)`` of every cell at ``t_end`` [s] given the records in ``obs`` and learned rates.

    Forward filtering (HMM prediction in closed form between records, correction with each hit or miss) of
    each cell's records up to ``t_end`` from its learned initial belief, then the prediction to ``t_end`` —
    the same recursion :func:`learn_rates` ends with, on any subset of the sessions (e.g.
    ``obs.without(later_sessions)`` for the map at the end of an earlier session, Tipaldi et al. 2013,
    Fig. 6).  Cells without records in ``obs`` get ``unseen`` when given (e.g. NaN: unknown, as an online
    system that has not looked there yet), else their stationary occupancy ``q_e / (q_e + q_x)`` when they
    have learned rates and the prior ``result.occupancy`` when they were never observed at all.

    Returns a flat ``(C,)`` array.
    """
    n_cells = obs.geometry.num_cells
    if result.entry_rate.size != n_cells:
        raise OptionError(f"the learned rates have {result.entry_rate.size} cells, the observations {n_cells}")
    counts = np.diff(obs.cell_offsets)
    cell_ids = np.nonzero(counts > 0)[0].astype(np.int64)
    if obs.last_time > t_end:  # the end of the data kept, without gathering every record's time
        raise OptionError(f"the observations go beyond t_end = {t_end:.3f} s (to {obs.last_time:.3f} s); drop the "
                          "later sessions first")
    qe = result.entry_rate[cell_ids]
    qx = result.exit_rate[cell_ids]
    ho = result.hit_occupied[cell_ids] if result.hit_occupied is not None else np.full(cell_ids.size, H_O)
    hf = result.hit_free[cell_ids] if result.hit_free is not None else np.full(cell_ids.size, H_F)
    out = np.empty(cell_ids.size)
    _filter_cells(cell_ids, obs.cell_offsets, obs.scan, obs.hit, obs.scan_times, qe, qx,
                  result.initial[cell_ids], ho, hf, float(t_end), out)
    if unseen is not None:
        belief = np.full(n_cells, float(unseen))
    else:
        tot = result.entry_rate + result.exit_rate
        with np.errstate(invalid="ignore", divide="ignore"):
            belief = np.where((result.observed > 0) & (tot > 0), result.entry_rate / tot, result.occupancy)
    belief[cell_ids] = out
    return belief


def smoothed_belief_at(obs, result, t: float) -> np.ndarray:
    """Belief ``P(occupied at t)`` of every cell given *all* its records in ``obs``, before and after ``t``.

    Forward–backward (Rabiner 1989, eq. 27) over each cell's records with its learned rates, evaluated at
    ``t`` [s]: the dynamic grid's estimate of the map at a moment it did not observe — for instance the map
    at the start of a session left out of the learning, from the sessions before and after it (the other
    sessions are what experience maps store, Churchill & Newman 2012).  The learned initial belief holds at
    the first record, or at ``t`` when ``t`` comes before it.  Cells without records get their stationary
    occupancy when they have rates, else the prior ``result.occupancy``.

    ``result``: a :class:`LearnResult`, or a :class:`~dyngrid.hmm.dynamic_grid.DynamicGrid` (which keeps no
    initial belief: its cells start from their stationary occupancy before their first record).
    Returns a flat ``(C,)`` array.
    """
    n_cells = obs.geometry.num_cells
    if np.asarray(result.entry_rate).size != n_cells:
        raise OptionError(f"the learned rates have {np.asarray(result.entry_rate).size} cells, the observations "
                          f"{n_cells}")
    entry = np.asarray(result.entry_rate, dtype=np.float64).ravel()
    exit_ = np.asarray(result.exit_rate, dtype=np.float64).ravel()
    initial = getattr(result, "initial", None)
    if initial is None:
        initial = stationary(entry, exit_, fallback=np.asarray(result.occupancy, dtype=np.float64).ravel())
    observed = getattr(result, "observed", None)
    if observed is None:
        observed = result.observations
    counts = np.diff(obs.cell_offsets)
    cell_ids = np.nonzero(counts > 0)[0].astype(np.int64)
    ho = (np.asarray(result.hit_occupied, dtype=np.float64).ravel()[cell_ids]
          if getattr(result, "hit_occupied", None) is not None else np.full(cell_ids.size, H_O))
    hf = (np.asarray(result.hit_free, dtype=np.float64).ravel()[cell_ids]
          if getattr(result, "hit_free", None) is not None else np.full(cell_ids.size, H_F))
    out = np.empty(cell_ids.size)
    _smooth_cells(cell_ids, obs.cell_offsets, obs.scan, obs.hit, obs.scan_times, entry[cell_ids],
                  exit_[cell_ids], np.asarray(initial, dtype=np.float64).ravel()[cell_ids], ho, hf,
                  float(t), out)
    tot = entry + exit_
    with np.errstate(invalid="ignore", divide="ignore"):
        belief = np.where((np.asarray(observed).ravel() > 0) & (tot > 0), entry / tot,
                          np.asarray(result.occupancy, dtype=np.float64).ravel())
    belief[cell_ids] = out
    return belief


def em_objective(times, hits, q_e, q_x, p0, h_o, h_f, alpha, beta) -> float:
    """The quantity each EM iteration (fixed observation model) cannot decrease: log-likelihood plus the log
    Gamma prior terms."""
    n = len(times)
    ll = em_estep(np.asarray(times, float), np.asarray(hits, np.uint8), q_e, q_x, p0, h_o, h_f, np.empty(n),
                  np.empty(n))[0]
    return ll + alpha * (math.log(q_e) + math.log(q_x)) - beta * (q_e + q_x)


__all__ = ["LearnOptions", "LearnResult", "learn_rates", "belief_at", "smoothed_belief_at", "em_cell", "em_estep",
           "em_objective", "predict", "filter_sequence"]

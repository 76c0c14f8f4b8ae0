"""A time-aware cell model: FreMEn, each cell's occupancy as a few periodic components of time.

FreMEn (Krajník et al., "FreMEn: Frequency Map Enhancement for Long-Term Mobile Robot Autonomy in Changing
Environments", IEEE T-RO 33(4), 2017) models the probability that a cell is occupied at absolute time ``t`` as

    p(t) = clip(p₀ + Σₖ aₖ cos(ωₖ t − φₖ), ε, 1 − ε)

with the few strongest components ``(aₖ, ωₖ, φₖ)`` of the cell's state history among candidate periods.  Here
the candidates are the week and its harmonics, ``T = 7 d / m`` for ``m = 1 … 28`` (:data:`DEFAULT_PERIODS`:
the week, 3.5 d, …, the day at ``m = 7``, 12 h, 8 h, 6 h at ``m = 14, 21, 28``).

**Learning** (:func:`learn_periodic`), from the same per-cell hit/miss records the HMM learner uses
(:class:`~dyngrid.hmm.observations.CellObservations`):

1. each session that observed a cell gives one sample: its time (the mean time of the cell's records in it)
   and the cell's state ``y = P(occupied | the session's hits and misses)`` under the observation model
   ``h_o``, ``h_f`` from an even prior (a session lasts minutes; the candidate periods are hours to a week);
2. ``p₀`` is the mean of ``y``; components are then added greedily, each time the candidate whose cosine and
   sine columns most reduce the residual sum of squares of the least-squares fit of ``y`` on ``[1, cos ωt,
   sin ωt …]`` (all coefficients refitted, a ridge of ``1e-6`` of each column's energy against collinearity).
   FreMEn's plain spectrum ``Σ (y − p₀) e^{−iωt}`` is the same fit when the samples cover whole periods evenly;
   a robot observes at some hours only, and the least-squares fit does not mistake that gap for a period.
   A component is kept only if ``n · ln(RSS_before / RSS_after) > 2 ln(n M / α)`` (``n`` samples, ``M``
   candidates, RSS floored at ``n · 10⁻³``): for samples without a period the left side of the best of ``M``
   candidates is about the largest of ``M`` χ²₂ variables, so a cell gets a false component with probability
   about ``α / n`` (``false_alarm`` α, default 0.01); BIC's ``2 ln n`` alone would accept one in about one
   cell in ``n / M``, with an amplitude of 0.2–0.3 at a hundred sessions.  A component also needs at least 3
   samples per parameter, and the cell's samples must span at least ``min_cycles`` of its period.  Cells whose data show
   no period keep ``p(t) = p₀``, the mean occupancy: the homogeneous model's stationary occupancy.
3. ``aₖ = √(cₖ² + sₖ²)``, ``φₖ = atan2(sₖ, cₖ)`` from the fitted cosine and sine coefficients; the phase is
   relative to ``t = 0`` of the logs' clock (for ipc times, 1970-01-01 00:00 UTC, a Thursday).

Cells never observed keep the prior (the static map, as the HMM learner), with no components.

**Use**: :meth:`PeriodicModel.occupancy_at` gives every cell's ``p(t)``; :func:`start_belief` the
``(H, W)`` P(occupied) at a run's start time that RBPF-HMM takes as its initial belief and as the belief
unobserved cells relax to (``SharedBelief(initial=b, stationary=b, t_initial=t)``).  The model is stored in
the dynamic grid's ``.npz`` next to the HMM rates (``dyngrid learn --model periodic``,
:mod:`dyngrid.hmm.dynamic_grid`): ``p₀`` as float32 and per component a float32 amplitude, a float32 phase and
a uint8 index into the table of periods, ``4 + 9 K`` bytes per cell (31 for ``K = 3``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numba import njit, prange

from dyngrid.config import NJIT, NJIT_PARALLEL
from dyngrid.errors import OptionError
from dyngrid.hmm.learn import session_run

DAY = 86400.0
WEEK = 7.0 * DAY
#: Candidate periods [s]: the week and its harmonics down to a quarter of a day.
DEFAULT_PERIODS = tuple(WEEK / m for m in range(1, 29))
#: The ridge on each non-constant column, relative to the column's energy.
RIDGE = 1e-6
#: Floor of the residual sum of squares per sample in the selection rule.
RSS_FLOOR = 1e-3
#: Samples needed per fitted parameter before a component may be added.
SAMPLES_PER_PARAMETER = 3


@dataclass(frozen=True)
class PeriodicOptions:
    """Options of :func:`learn_periodic`.

    Parameters
    ----------
    components : int
        Most components per cell (FreMEn's order; default 3).
    periods : tuple of float
        Candidate periods [s] (default :data:`DEFAULT_PERIODS`), at most 255.
    min_cycles : float
        A period is a candidate for a cell only if the cell's samples span this many periods (default 1).
    eps : float
        ``p(t)`` is clipped to ``[eps, 1 − eps]``.
    h_o, h_f : float
        Observation model of the per-session state: P(hit | occupied), P(hit | free).
    false_alarm : float
        α of the selection rule (module docstring): a cell without a period gets a component with
        probability about α / (its number of sessions).
    """

    components: int = 3
    periods: tuple = DEFAULT_PERIODS
    min_cycles: float = 1.0
    eps: float = 0.01
    h_o: float = 0.9
    h_f: float = 0.1
    false_alarm: float = 0.01

    def __post_init__(self):
        if isinstance(self.components, bool) or not isinstance(self.components, int) or not 0 <= self.components <= 16:
            raise OptionError(f"components must be an integer in 0..16, got {self.components!r}")
        p = np.asarray(self.periods, dtype=float)
        if p.ndim != 1 or not 1 <= p.size <= 255 or not np.all(np.isfinite(p) & (p > 0)):
            raise OptionError("periods must be 1 to 255 positive finite numbers of seconds")
        if not (math.isfinite(self.min_cycles) and self.min_cycles >= 0):
            raise OptionError(f"min_cycles must be >= 0, got {self.min_cycles}")
        if not 0.0 <= self.eps < 0.5:
            raise OptionError(f"eps must lie in [0, 0.5), got {self.eps}")
        if not 0.0 < self.h_f < self.h_o < 1.0:
            raise OptionError(f"need 0 < h_f < h_o < 1, got h_o={self.h_o}, h_f={self.h_f}")
        if not 0.0 < self.false_alarm < 1.0:
            raise OptionError(f"false_alarm must lie in (0, 1), got {self.false_alarm}")


@dataclass
class PeriodicModel:
    """Per-cell FreMEn components on an ``(H, W)`` grid.

    Attributes
    ----------
    p0 : (H, W) float32
        The constant term (the mean occupancy of the samples when the cell has no component; with components,
        the fit's intercept, which may lie outside [0, 1]).
    amplitude, phase : (H, W, K) float32
        ``aₖ >= 0`` and ``φₖ`` [rad] of each component (unused components: amplitude 0).
    index : (H, W, K) uint8
        Each component's period, an index into ``periods``.
    periods : (P,) float64
        Candidate periods [s].
    eps : float
        Clip of ``p(t)``.
    samples : (H, W) int32
        Sessions each cell was learned from (0: the prior).
    """

    p0: np.ndarray
    amplitude: np.ndarray
    phase: np.ndarray
    index: np.ndarray
    periods: np.ndarray
    eps: float = 0.01
    samples: np.ndarray | None = None

    def __post_init__(self):
        self.p0 = np.asarray(self.p0, dtype=np.float32)
        self.amplitude = np.asarray(self.amplitude, dtype=np.float32)
        self.phase = np.asarray(self.phase, dtype=np.float32)
        self.index = np.asarray(self.index, dtype=np.uint8)
        self.periods = np.asarray(self.periods, dtype=np.float64)
        if self.amplitude.ndim != 3 or self.amplitude.shape[:2] != self.p0.shape:
            raise OptionError(f"amplitude has shape {self.amplitude.shape}, the grid is {self.p0.shape}")
        if self.phase.shape != self.amplitude.shape or self.index.shape != self.amplitude.shape:
            raise OptionError("amplitude, phase and index need the same shape")
        if self.samples is None:
            self.samples = np.zeros(self.p0.shape, dtype=np.int32)

    @property
    def shape(self) -> tuple:
        return self.p0.shape

    @property
    def components(self) -> int:
        return int(self.amplitude.shape[2])

    @property
    def bytes_per_cell(self) -> float:
        """Bytes of the model per cell: p₀ and each component's amplitude, phase and period index."""
        n = self.p0.size
        return (self.p0.nbytes + self.amplitude.nbytes + self.phase.nbytes + self.index.nbytes) / max(n, 1)

    def used_components(self) -> np.ndarray:
        """Number of components with a non-zero amplitude per cell, ``(H, W)``."""
        return np.count_nonzero(self.amplitude > 0, axis=2)

    def occupancy_at(self, t: float) -> np.ndarray:
        """``p(t)`` of every cell at absolute time ``t`` [s] (the logs' clock), ``(H, W)`` float64."""
        t = float(t)
        if not math.isfinite(t):
            raise OptionError(f"t must be a finite time [s], got {t}")
        omega = 2.0 * np.pi / self.periods[self.index.astype(np.int64)]
        # reduce ω·t modulo 2π per period first: t ~ 1.8e9 s, ω·t ~ 1e5 rad
        wt = np.mod(t, self.periods)[self.index.astype(np.int64)] * omega
        p = self.p0.astype(np.float64) + np.sum(self.amplitude.astype(np.float64)
                                                * np.cos(wt - self.phase.astype(np.float64)), axis=2)
        return np.clip(p, self.eps, 1.0 - self.eps)


# ----------------------------------------------------------------------------------------------- kernels
@njit(**NJIT_PARALLEL)
def _count_session_samples(cell_ids, offsets, rec_scan, scan_session, out_n):
    for j in prange(cell_ids.shape[0]):
        c = cell_ids[j]
        n = 0
        prev = -1
        for k in range(offsets[c], offsets[c + 1]):
            s = scan_session[rec_scan[k]]
            if s != prev:
                n += 1
                prev = s
        out_n[j] = n


@njit(**NJIT_PARALLEL)
def _session_samples(cell_ids, offsets, rec_scan, rec_hit, scan_times, scan_session, llr_hit, llr_miss,
                     starts, out_t, out_y):
    """Per cell, per session of its records (they are in time order): mean time and P(occ | records)."""
    for j in prange(cell_ids.shape[0]):
        c = cell_ids[j]
        k = offsets[c]
        hi = offsets[c + 1]
        m = starts[j]
        while k < hi:
            k, llr, tm = session_run(k, hi, rec_scan, rec_hit, scan_times, scan_session, llr_hit, llr_miss)
            out_t[m] = tm
            if llr >= 0.0:
                out_y[m] = 1.0 / (1.0 + math.exp(-llr))
            else:
                e = math.exp(llr)
                out_y[m] = e / (1.0 + e)
            m += 1


@njit(**NJIT)
def _solve_subset(G, b, cols, ncol, ridge, A, r, beta):
    """Least squares on the columns ``cols[:ncol]`` of the design from its Gram matrix ``G`` and ``b = Xᵀy``
    (Gaussian elimination with partial pivoting in the scratch ``A``, ``r``); writes ``beta[:ncol]`` and
    returns ``βᵀ (Xᵀy)``, so that RSS = ``yᵀy − βᵀ (Xᵀy)``."""
    for i in range(ncol):
        ci = cols[i]
        r[i] = b[ci]
        for k in range(ncol):
            A[i, k] = G[ci, cols[k]]
        if ci > 0:
            A[i, i] += ridge * G[ci, ci]
    for i in range(ncol):
        piv = i
        for k in range(i + 1, ncol):
            if abs(A[k, i]) > abs(A[piv, i]):
                piv = k
        if piv != i:
            for k in range(ncol):
                A[i, k], A[piv, k] = A[piv, k], A[i, k]
            r[i], r[piv] = r[piv], r[i]
        d = A[i, i]
        if d == 0.0:
            d = 1e-300
        for k in range(i + 1, ncol):
            f = A[k, i] / d
            if f != 0.0:
                for m in range(i, ncol):
                    A[k, m] -= f * A[i, m]
                r[k] -= f * r[i]
    for i in range(ncol - 1, -1, -1):
        acc = r[i]
        for k in range(i + 1, ncol):
            acc -= A[i, k] * beta[k]
        d = A[i, i]
        beta[i] = acc / (d if d != 0.0 else 1e-300)
    fit = 0.0
    for i in range(ncol):
        fit += beta[i] * b[cols[i]]
    return fit


@njit(**NJIT)
def fit_cell(t, y, periods, max_comp, min_cycles, false_alarm, out_amp, out_phase, out_idx):
    """Greedy FreMEn fit of one cell's samples ``(t [s], y)``, ``t`` increasing (see the module docstring).

    Writes up to ``max_comp`` components into ``out_amp``, ``out_phase``, ``out_idx`` (amplitude 0 for the
    unused ones), strongest first, and returns ``p₀``.  The design's column 0 is the constant, columns
    ``2m + 1``, ``2m + 2`` the cosine and sine of period ``m``.
    """
    n = t.shape[0]
    M = periods.shape[0]
    for k in range(out_amp.shape[0]):
        out_amp[k] = 0.0
        out_phase[k] = 0.0
        out_idx[k] = 0
    ybar = 0.0
    for i in range(n):
        ybar += y[i]
    ybar /= n
    rss0 = 0.0
    for i in range(n):
        rss0 += (y[i] - ybar) ** 2
    floor = n * RSS_FLOOR
    thr = 2.0 * math.log(n * periods.shape[0] / false_alarm)
    # no component can pay for itself: too few samples, or too little variance (walls, lanes)
    if max_comp == 0 or n < SAMPLES_PER_PARAMETER * 3 or n * math.log((rss0 + floor) / floor) <= thr:
        return ybar
    span = t[n - 1] - t[0]
    C = 1 + 2 * M
    X = np.empty((n, C))
    for i in range(n):
        X[i, 0] = 1.0
        for m in range(M):
            a = 2.0 * math.pi * (t[i] % periods[m]) / periods[m]
            X[i, 2 * m + 1] = math.cos(a)
            X[i, 2 * m + 2] = math.sin(a)
    G = np.zeros((C, C))
    b = np.zeros(C)
    for i in range(n):
        for u in range(C):
            xu = X[i, u]
            b[u] += xu * y[i]
            for v in range(u, C):
                G[u, v] += xu * X[i, v]
    for u in range(C):
        for v in range(u + 1, C):
            G[v, u] = G[u, v]
    yy = 0.0
    for i in range(n):
        yy += y[i] * y[i]
    nmax = 1 + 2 * max_comp
    cols = np.zeros(nmax, dtype=np.int64)
    A = np.empty((nmax, nmax))
    r = np.empty(nmax)
    beta = np.empty(nmax)
    best_beta = np.zeros(nmax)
    best_beta[0] = ybar
    ncol = 1
    chosen = np.zeros(M, dtype=np.bool_)
    order = np.zeros(max_comp, dtype=np.int64)
    rss_prev = rss0
    ncomp = 0
    for step in range(max_comp):
        if n < SAMPLES_PER_PARAMETER * (ncol + 2):
            break
        best_m = -1
        best_rss = 1e300
        for m in range(M):
            if chosen[m] or span < min_cycles * periods[m]:
                continue
            cols[ncol] = 2 * m + 1
            cols[ncol + 1] = 2 * m + 2
            fit = _solve_subset(G, b, cols, ncol + 2, RIDGE, A, r, beta)
            rss = max(yy - fit, 0.0)
            if rss < best_rss:
                best_rss = rss
                best_m = m
        if best_m < 0:
            break
        if n * math.log((rss_prev + floor) / (best_rss + floor)) <= thr:
            break
        chosen[best_m] = True
        cols[ncol] = 2 * best_m + 1
        cols[ncol + 1] = 2 * best_m + 2
        ncol += 2
        order[ncomp] = best_m
        ncomp += 1
        rss_prev = best_rss
        _solve_subset(G, b, cols, ncol, RIDGE, A, r, best_beta)
    for k in range(ncomp):
        c_ = best_beta[1 + 2 * k]
        s_ = best_beta[2 + 2 * k]
        out_amp[k] = math.sqrt(c_ * c_ + s_ * s_)
        out_phase[k] = math.atan2(s_, c_)
        out_idx[k] = order[k]
    return best_beta[0]


@njit(**NJIT_PARALLEL)
def _fit_cells(starts, t_all, y_all, periods, max_comp, min_cycles, false_alarm, out_p0, out_amp, out_phase,
               out_idx):
    for j in prange(starts.shape[0] - 1):
        lo = starts[j]
        hi = starts[j + 1]
        out_p0[j] = fit_cell(t_all[lo:hi], y_all[lo:hi], periods, max_comp, min_cycles, false_alarm, out_amp[j],
                             out_phase[j], out_idx[j])


# ------------------------------------------------------------------------------------------------ fronts
def session_samples(obs, h_o: float = 0.9, h_f: float = 0.1):
    """The per-session samples of every observed cell: ``(cell_ids (J,), starts (J + 1,), t (N,), y (N,))`` —
    cell ``cell_ids[j]`` owns samples ``starts[j]:starts[j + 1]``, in time order (see the module docstring)."""
    counts = np.diff(obs.cell_offsets)
    cell_ids = np.nonzero(counts > 0)[0].astype(np.int64)
    n = np.empty(cell_ids.size, dtype=np.int64)
    _count_session_samples(cell_ids, obs.cell_offsets, obs.scan, obs.scan_session, n)
    starts = np.zeros(cell_ids.size + 1, dtype=np.int64)
    np.cumsum(n, out=starts[1:])
    t = np.empty(int(starts[-1]))
    y = np.empty(int(starts[-1]))
    _session_samples(cell_ids, obs.cell_offsets, obs.scan, obs.hit, obs.scan_times, obs.scan_session,
                     math.log(h_o / h_f), math.log((1.0 - h_o) / (1.0 - h_f)), starts, t, y)
    return cell_ids, starts, t, y


def fit_samples(t, y, options: PeriodicOptions | None = None):
    """FreMEn fit of one series of samples ``(t [s], y in [0, 1])``: ``(p0, amplitudes, phases, periods)``
    of the components kept (strongest first)."""
    opt = options or PeriodicOptions()
    t = np.ascontiguousarray(t, dtype=np.float64)
    y = np.ascontiguousarray(y, dtype=np.float64)
    if t.ndim != 1 or t.shape != y.shape or t.size == 0:
        raise OptionError("t and y must be non-empty 1-D arrays of the same length")
    order = np.argsort(t, kind="stable")
    periods = np.asarray(opt.periods, dtype=np.float64)
    K = opt.components
    amp, ph, idx = np.zeros(max(K, 1)), np.zeros(max(K, 1)), np.zeros(max(K, 1), dtype=np.int64)
    p0 = fit_cell(t[order], y[order], periods, K, float(opt.min_cycles), float(opt.false_alarm), amp, ph, idx)
    used = amp > 0
    return float(p0), amp[used], ph[used], periods[idx[used]]


def learn_periodic(obs, options: PeriodicOptions | None = None, prior_occupancy=None) -> PeriodicModel:
    """Learn every cell's FreMEn components from its hit/miss records.

    Parameters
    ----------
    obs : CellObservations
    options : PeriodicOptions
    prior_occupancy : (H, W) array, optional
        ``p₀`` of never-observed cells (NaN → 0.5), usually the static map; default 0.5.
    """
    opt = options or PeriodicOptions()
    geom = obs.geometry
    H, W = geom.shape
    K = opt.components
    cell_ids, starts, t, y = session_samples(obs, opt.h_o, opt.h_f)
    J = cell_ids.size
    periods = np.asarray(opt.periods, dtype=np.float64)
    p0 = np.empty(J)
    amp = np.zeros((J, max(K, 1)))
    ph = np.zeros((J, max(K, 1)))
    idx = np.zeros((J, max(K, 1)), dtype=np.int64)
    _fit_cells(starts, t, y, periods, K, float(opt.min_cycles), float(opt.false_alarm), p0, amp, ph, idx)
    if prior_occupancy is None:
        full_p0 = np.full(H * W, 0.5)
    else:
        pu = np.asarray(prior_occupancy, dtype=np.float64).reshape(-1)
        if pu.size != H * W:
            raise OptionError(f"prior_occupancy has {pu.size} cells, the grid {H * W}")
        full_p0 = np.where(np.isfinite(pu), pu, 0.5)
    full_p0[cell_ids] = p0
    A = np.zeros((H * W, K), dtype=np.float32)
    P = np.zeros((H * W, K), dtype=np.float32)
    I = np.zeros((H * W, K), dtype=np.uint8)
    A[cell_ids] = amp[:, :K]
    P[cell_ids] = ph[:, :K]
    I[cell_ids] = idx[:, :K]
    samples = np.zeros(H * W, dtype=np.int32)
    samples[cell_ids] = np.diff(starts)
    return PeriodicModel(full_p0.reshape(H, W), A.reshape(H, W, K), P.reshape(H, W, K), I.reshape(H, W, K),
                         periods, float(opt.eps), samples.reshape(H, W))


def start_belief(model, t: float) -> np.ndarray:
    """The ``(H, W)`` P(occupied) a localizer starts from at time ``t`` [s].

    ``model``: a :class:`PeriodicModel`, or a :class:`~dyngrid.hmm.dynamic_grid.DynamicGrid` — with a periodic
    model (``dyngrid learn --model periodic``) its ``p(t)``; a homogeneous one gives its stationary occupancy,
    the belief its cells relax to.  For RBPF-HMM: ``b = start_belief(grid, t0)`` and
    ``SharedBelief(map, grid.entry_rate, grid.exit_rate, stationary=b, initial=b, t_initial=t0)``.
    """
    if isinstance(model, PeriodicModel):
        return model.occupancy_at(t)
    periodic = getattr(model, "periodic", None)
    if periodic is not None:
        return periodic.occupancy_at(t)
    return np.asarray(model.stationary, dtype=np.float64)


__all__ = ["DEFAULT_PERIODS", "PeriodicOptions", "PeriodicModel", "learn_periodic", "fit_samples", "fit_cell",
           "session_samples", "start_belief"]

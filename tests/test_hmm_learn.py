"""Learning the rates: the E-step against a Van Loan oracle, EM monotonicity, planted-parameter recovery,
counting vs EM, priors for rarely/never-seen cells."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings, strategies as st

from dyngrid.errors import OptionError
from dyngrid.grid.traversal import GridGeometry
from dyngrid.hmm.learn import LearnOptions, em_estep, em_objective, learn_rates
from dyngrid.hmm.model import stationary
from dyngrid.hmm.observations import CellObservations
from naive_hmm import naive_estep, simulate_ctmc

H_O, H_F = 0.9, 0.1


@settings(max_examples=60, deadline=None)
@given(st.integers(0, 10_000), st.floats(1e-3, 0.5), st.floats(1e-3, 0.5), st.floats(0.02, 0.98),
       st.integers(1, 30))
def test_estep_matches_van_loan_oracle(seed, q_e, q_x, p0, n):
    rng = np.random.default_rng(seed)
    times = np.cumsum(rng.exponential(3.0, n)) + rng.uniform(0, 2)
    hits = (rng.random(n) < 0.4).astype(np.uint8)
    got = em_estep(times, hits, q_e, q_x, p0, H_O, H_F, np.empty(n), np.empty(n))
    ref = naive_estep(times, hits, q_e, q_x, p0, H_O, H_F)
    np.testing.assert_allclose(got, ref, rtol=1e-7, atol=1e-9)
    # expected times add up to the observed span
    assert abs(got[3] + got[4] - (times[-1] - times[0])) < 1e-8 * max(1.0, times[-1])


def test_em_objective_never_decreases():
    rng = np.random.default_rng(5)
    alpha, beta = 0.2, 60.0
    for trial in range(8):
        qe_t, qx_t = rng.uniform(0.005, 0.1, 2)
        times = np.cumsum(rng.exponential(4.0, 300))
        _, hits = simulate_ctmc(rng, qe_t, qx_t, times, H_O, H_F)
        q_e, q_x, p0 = 0.3, 0.01, 0.5
        prev = -np.inf
        for _ in range(25):
            obj = em_objective(times, hits, q_e, q_x, p0, H_O, H_F, alpha, beta)
            assert obj >= prev - 1e-9
            prev = obj
            _, n01, n10, t0, t1, gam, *_ = em_estep(times, hits, q_e, q_x, p0, H_O, H_F, np.empty(len(times)),
                                                 np.empty(len(times)))
            q_e, q_x = (n01 + alpha) / (t0 + beta), (n10 + alpha) / (t1 + beta)
            p0 = min(max(gam, 1e-12), 1 - 1e-12)


def planted(rng, q_e, q_x, n_obs, mean_gap, sessions=None):
    """Records of cells with planted rates, observed at exponential gaps (or in sessions)."""
    cells, times, hits, sess = [], [], [], []
    for c, (a, b) in enumerate(zip(q_e, q_x)):
        if sessions is None:
            t = np.cumsum(rng.exponential(mean_gap, n_obs))
            s = np.zeros(n_obs, np.int32)
        else:
            n_sess, per, length, gap = sessions
            t = (np.arange(n_sess)[:, None] * gap + np.sort(rng.uniform(0, length, (n_sess, per)), axis=1)).ravel()
            s = np.repeat(np.arange(n_sess, dtype=np.int32), per)
        _, h = simulate_ctmc(rng, a, b, t, H_O, H_F)
        cells.append(np.full(t.size, c))
        times.append(t)
        hits.append(h)
        sess.append(s)
    return (np.concatenate(cells), np.concatenate(times), np.concatenate(hits), np.concatenate(sess))


def test_planted_rates_recovered_by_em_within_10_percent():
    rng = np.random.default_rng(2024)
    n_cells = 12
    q_e = rng.uniform(1 / 200, 1 / 20, n_cells)
    q_x = rng.uniform(1 / 200, 1 / 20, n_cells)
    # the records of all cells interleave in time, as in a log
    cells, times, hits, sess = planted(rng, q_e, q_x, n_obs=30_000, mean_gap=5.0)
    geom = GridGeometry(4, 4, 0.1)  # 16 cells, 4 never observed
    obs = CellObservations.from_sequences(geom, cells, times, hits, sess)
    res = learn_rates(obs, LearnOptions(method="em", prior_rate=0.01, prior_time=10.0))
    err_e = np.abs(res.entry_rate[:n_cells] / q_e - 1)
    err_x = np.abs(res.exit_rate[:n_cells] / q_x - 1)
    assert err_e.max() < 0.10 and err_x.max() < 0.10, (err_e, err_x)
    # typical accuracy is much better than the bound
    assert np.median(np.concatenate([err_e, err_x])) < 0.04
    assert (res.observed[:n_cells] == 30_000).all() and (res.observed[n_cells:] == 0).all()
    # unobserved cells: static prior (0.5, frozen)
    assert (res.entry_rate[n_cells:] == 0).all() and (res.occupancy[n_cells:] == 0.5).all()


def test_count_and_em_agree_on_sessions():
    # slow changes (hours) observed in short sessions every 15 min: both estimators see the same transitions
    rng = np.random.default_rng(7)
    n_cells = 8
    q_e = rng.uniform(1 / (12 * 3600), 1 / (4 * 3600), n_cells)
    q_x = rng.uniform(1 / (12 * 3600), 1 / (4 * 3600), n_cells)
    cells, times, hits, sess = planted(rng, q_e, q_x, 0, 0, sessions=(4000, 20, 60.0, 900.0))
    obs = CellObservations.from_sequences(GridGeometry(n_cells, 1, 0.1), cells, times, hits, sess)
    opt = dict(prior_rate=1 / 3600, prior_time=600.0)
    em = learn_rates(obs, LearnOptions(method="em", **opt))
    ct = learn_rates(obs, LearnOptions(method="count", **opt))
    for a, b in ((em.entry_rate, ct.entry_rate), (em.exit_rate, ct.exit_rate)):
        assert np.abs(a / b - 1).max() < 0.10
    pi_em = stationary(em.entry_rate, em.exit_rate)
    pi_ct = stationary(ct.entry_rate, ct.exit_rate)
    assert np.abs(pi_em - pi_ct).max() < 0.03
    # and both near the planted stationary occupancy (sampling error of ~150 cycles)
    assert np.abs(pi_em - stationary(q_e, q_x)).max() < 0.1


def test_rarely_seen_cells_keep_sane_rates_and_walls_lanes():
    geom = GridGeometry(3, 1, 0.1)
    day = np.arange(12) * 3600.0
    # cell 0: a wall, hit in 12 hourly sessions of 20 scans; cell 1: a lane, missed; cell 2: seen once
    t = np.concatenate([(day[:, None] + np.arange(20)[None, :] * 0.5).ravel()] * 2 + [np.array([1000.0])])
    cells = np.concatenate([np.zeros(240), np.ones(240), [2]]).astype(int)
    hits = np.concatenate([np.ones(240), np.zeros(240), [1]]).astype(np.uint8)
    sess = np.concatenate([np.repeat(np.arange(12), 20)] * 2 + [np.array([0])])
    obs = CellObservations.from_sequences(geom, cells, t, hits, sess)
    for method in ("em", "count"):
        res = learn_rates(obs, LearnOptions(method=method))
        pi = stationary(res.entry_rate, res.exit_rate)
        assert pi[0] > 0.95 and pi[1] < 0.05, (method, pi)
        # one observation: rates stay at the prior mean (1/86400 s⁻¹) within a factor of 2
        assert 0.5 / 86400 < res.entry_rate[2] < 2 / 86400 and 0.5 / 86400 < res.exit_rate[2] < 2 / 86400
        assert np.all(np.isfinite(res.occupancy)) and res.occupancy[0] > 0.9 and res.occupancy[1] < 0.1


def test_options_validated():
    with pytest.raises(OptionError):
        LearnOptions(method="magic")
    with pytest.raises(OptionError):
        LearnOptions(h_o=0.1, h_f=0.9)
    with pytest.raises(OptionError):
        LearnOptions(prior_time=0)


def test_learned_observation_model_recovers_a_weak_sensor():
    # a cell that returns hits only 60 % of the time while occupied (a partly covered cell), slow changes
    rng = np.random.default_rng(9)
    q_e, q_x = 1 / 600.0, 1 / 900.0
    times = np.cumsum(rng.exponential(2.0, 40_000))
    pi = q_e / (q_e + q_x)
    state = int(rng.random() < pi)
    states = np.empty(times.size, np.uint8)
    nxt = times[0] + rng.exponential(1 / (q_e if state == 0 else q_x))
    for k, t in enumerate(times):
        while nxt <= t:
            state = 1 - state
            nxt += rng.exponential(1 / (q_e if state == 0 else q_x))
        states[k] = state
    hits = (rng.random(times.size) < np.where(states == 1, 0.6, 0.05)).astype(np.uint8)
    obs = CellObservations.from_sequences(GridGeometry(1, 1, 0.1), np.zeros(times.size, int), times, hits)
    res = learn_rates(obs, LearnOptions(method="em", learn_observation=True, observation_prior=5.0,
                                        prior_rate=1e-3, prior_time=10.0))
    assert abs(res.hit_occupied[0] - 0.6) < 0.03 and abs(res.hit_free[0] - 0.05) < 0.02
    assert abs(res.entry_rate[0] / q_e - 1) < 0.15 and abs(res.exit_rate[0] / q_x - 1) < 0.15
    # with the shared 0.9 / 0.1 model the same data look like a cell flickering much faster
    fixed = learn_rates(obs, LearnOptions(method="em", prior_rate=1e-3, prior_time=10.0))
    assert fixed.exit_rate[0] > 2 * q_x


def test_belief_at_an_earlier_session_equals_filtering_that_cell():
    """``belief_at`` on the first two of three sessions = the scalar forward filter of each cell's records up
    to then plus the closed-form prediction (oracle: :func:`filter_sequence`, :func:`predict_scalar`); on all
    sessions at the end it equals the learner's own final belief."""
    from dyngrid.hmm.learn import belief_at
    from dyngrid.hmm.model import filter_sequence, predict_scalar

    rng = np.random.default_rng(5)
    cells, times, hits, sess = [], [], [], []
    for c in range(6):
        for k in range(3):
            t = np.sort(rng.uniform(k * 3600.0, k * 3600.0 + 300.0, 25))
            occ = rng.random() < 0.5
            h = (rng.random(t.size) < (0.9 if occ else 0.1)).astype(int)
            cells.append(np.full(t.size, c))
            times.append(t)
            hits.append(h)
            sess.append(np.full(t.size, k))
    cells, times, hits, sess = (np.concatenate(a) for a in (cells, times, hits, sess))
    geom = GridGeometry(7, 1, 0.1)  # cell 6 is never observed
    obs = CellObservations.from_sequences(geom, cells, times, hits, sess)
    res = learn_rates(obs, LearnOptions(method="em"), prior_occupancy=np.full(7, 0.3))
    np.testing.assert_allclose(belief_at(obs, res, obs.last_time), res.occupancy, atol=1e-12)
    early = obs.without([2])
    t_end = early.last_time + 600.0
    b = belief_at(early, res, t_end)
    for c in range(6):
        m = (cells == c) & (sess < 2)
        o = np.argsort(times[m], kind="stable")
        t, h = times[m][o], hits[m][o]
        p = filter_sequence(res.initial[c], res.entry_rate[c], res.exit_rate[c], t[0], t, h,
                            res.hit_occupied[c], res.hit_free[c])
        p = predict_scalar(p, res.entry_rate[c], res.exit_rate[c], t_end - t[-1])
        assert b[c] == pytest.approx(p, abs=1e-9)
    assert b[6] == pytest.approx(0.3)  # never observed: the prior
    with pytest.raises(OptionError, match="beyond"):
        belief_at(obs, res, early.last_time)


def test_belief_at_unseen_cells_can_be_unknown():
    from dyngrid.hmm.learn import belief_at

    geom = GridGeometry(3, 1, 0.1)
    t = np.arange(20.0)
    obs = CellObservations.from_sequences(geom, np.r_[np.zeros(10, int), np.ones(10, int)], t,
                                          np.r_[np.ones(10, int), np.zeros(10, int)],
                                          np.r_[np.zeros(10, int), np.ones(10, int)])
    res = learn_rates(obs, LearnOptions(method="count"), prior_occupancy=np.full(3, 0.4))
    early = obs.without([1])  # cell 1 has no records before then, cell 2 none at all
    b = belief_at(early, res, early.last_time, unseen=np.nan)
    assert np.isfinite(b[0]) and b[0] > 0.5 and np.isnan(b[1]) and np.isnan(b[2])
    b2 = belief_at(early, res, early.last_time)
    assert b2[1] == pytest.approx(stationary(res.entry_rate[1], res.exit_rate[1])) and b2[2] == pytest.approx(0.4)


def _brute_smoothed(p0, q_e, q_x, times, hits, t_query, h_o, h_f):
    """P(occ at t_query | records) by summing the joint over every state path at the record times and at
    ``t_query`` (2^(K+1) paths; the transition matrices from scipy's matrix exponential).  The chain holds
    ``p0`` at the earliest of those times."""
    from itertools import product

    from scipy.linalg import expm

    Q = np.array([[-q_e, q_e], [q_x, -q_x]])
    ts = np.r_[times, t_query]
    order = np.argsort(ts, kind="stable")
    ts = ts[order]
    is_query = order == len(times)
    emis = {}
    for pos, o in enumerate(order):
        if o < len(times):
            emis[pos] = (h_f, h_o) if hits[o] else (1 - h_f, 1 - h_o)
    P = [expm(Q * (ts[k] - ts[k - 1])) for k in range(1, len(ts))]
    num = den = 0.0
    for path in product((0, 1), repeat=len(ts)):
        w = (1 - p0, p0)[path[0]]
        for k in range(1, len(ts)):
            w *= P[k - 1][path[k - 1], path[k]]
        for pos, e in emis.items():
            w *= e[path[pos]]
        den += w
        num += w * path[int(np.flatnonzero(is_query)[0])]
    return num / den


@settings(max_examples=25, deadline=None)
@given(st.integers(0, 10_000), st.floats(1e-3, 0.3), st.floats(1e-3, 0.3), st.floats(0.05, 0.95),
       st.integers(1, 7), st.floats(-0.2, 1.2))
def test_smoothed_belief_matches_path_enumeration(seed, q_e, q_x, p0, n, where):
    """``smoothed_belief_at`` (forward–backward joined at t) = the posterior by enumerating every state path,
    with the query before, between and after the records (oracle: scipy ``expm`` transition matrices)."""
    from types import SimpleNamespace

    from dyngrid.hmm.learn import smoothed_belief_at

    rng = np.random.default_rng(seed)
    times = np.cumsum(rng.exponential(5.0, n))
    hits = (rng.random(n) < 0.5).astype(int)
    t_query = times[0] + where * (times[-1] - times[0]) + (where - 0.5) * 4.0
    geom = GridGeometry(2, 1, 0.1)
    obs = CellObservations.from_sequences(geom, np.zeros(n, int), times, hits, np.zeros(n, int))
    res = SimpleNamespace(entry_rate=np.array([q_e, 0.0]), exit_rate=np.array([q_x, 0.0]),
                          initial=np.array([p0, 0.5]), occupancy=np.array([p0, 0.25]),
                          observed=np.array([n, 0]), hit_occupied=None, hit_free=None)
    b = smoothed_belief_at(obs, res, t_query)
    # p0 holds at the first record, or at t_query when that comes first (the belief before any record)
    ref = _brute_smoothed(p0, q_e, q_x, times, hits, t_query, H_O, H_F)
    assert b[0] == pytest.approx(ref, abs=1e-9)
    assert b[1] == pytest.approx(0.25)  # never observed, no rates: the prior


def test_smoothed_belief_after_the_last_record_is_the_filter():
    """With no record after ``t`` the smoother is :func:`belief_at`'s forward filter."""
    from dyngrid.hmm.learn import belief_at, smoothed_belief_at

    rng = np.random.default_rng(2)
    geom = GridGeometry(4, 1, 0.1)
    cells = np.repeat(np.arange(3), 30)
    times = np.tile(np.sort(rng.uniform(0, 600, 30)), 3)
    hits = (rng.random(90) < 0.5).astype(int)
    obs = CellObservations.from_sequences(geom, cells, times, hits, np.zeros(90, int))
    res = learn_rates(obs, LearnOptions(method="em", prior_rate=1e-3, prior_time=100.0))
    t = obs.last_time + 300.0
    np.testing.assert_allclose(smoothed_belief_at(obs, res, t), belief_at(obs, res, t), atol=1e-12)


def test_transitions_counted_and_a_car_seen_once_after_days_is_changed():
    """Four days of hourly sessions (7:00-18:00, 20 records each): cell 0 free for three and a half days, then
    occupied in the last 4 sessions (one entry, never seen leaving); cell 1 a wall; cell 2 a lane; cell 3 a
    spot occupied 9:00-16:00 every day (one entry and one exit a day).  The learners count the changes
    (counting: exactly; EM: their expectation, within 0.01 where the sessions show every change); by rate alone the car that came once after days of
    free data is a wall (its entry rate ~1/(3.5 d) is below the 2/day threshold), by its count it changed."""
    from dyngrid.hmm.dynamic_grid import dynamic_cells

    days, hours = 4, np.arange(7, 19)
    sess_t = np.array([d * 86400.0 + h * 3600.0 for d in range(days) for h in hours])
    n_s = sess_t.size
    hour = np.tile(hours, days)
    occupied = np.zeros((4, n_s), bool)
    occupied[0, -4:] = True
    occupied[1] = True
    occupied[3] = (hour >= 9) & (hour <= 16)
    cells, t, hits, sess = [], [], [], []
    for c in range(4):
        for s in range(n_s):
            cells.append(np.full(20, c))
            t.append(sess_t[s] + np.arange(20) * 0.5)
            hits.append(np.full(20, occupied[c, s], np.uint8))
            sess.append(np.full(20, s, np.int32))
    obs = CellObservations.from_sequences(GridGeometry(4, 1, 0.1), np.concatenate(cells), np.concatenate(t),
                                          np.concatenate(hits), np.concatenate(sess))
    for method in ("count", "em"):
        res = learn_rates(obs, LearnOptions(method=method))
        if method == "count":
            np.testing.assert_array_equal(res.transitions, [1.0, 0.0, 0.0, 2.0 * days])
        else:  # EM also expects unseen round trips in the gaps between sessions of a cell that flips daily
            np.testing.assert_allclose(res.transitions[:3], [1.0, 0.0, 0.0], atol=0.01)
            assert res.transitions[3] >= 2.0 * days
        pi = stationary(res.entry_rate, res.exit_rate)
        by_rate = dynamic_cells(res.entry_rate, res.exit_rate, pi, "changed")
        by_count = dynamic_cells(res.entry_rate, res.exit_rate, pi, "changed", transitions=res.transitions)
        assert max(res.entry_rate[0], res.exit_rate[0]) < 2.0 / 86400.0, method
        assert by_rate.tolist() == [False, False, False, True], method
        assert by_count.tolist() == [True, False, False, True], method


@settings(max_examples=40, deadline=None)
@given(st.integers(0, 10_000), st.integers(2, 12), st.floats(0.05, 0.95))
def test_counts_add_no_cell_to_the_rate_rule_within_half_a_day(seed, n_sessions, p_occ):
    """Counting learner, records spanning under half a day (one day of hourly sessions): every cell with a
    counted change already has a rate above 2/day (one change in at most ``T`` seconds gives at least
    ``1/(T + β)``), so the "changed" rule with counts is the rule by rate alone there."""
    from dyngrid.hmm.dynamic_grid import dynamic_cells

    rng = np.random.default_rng(seed)
    n_cells = 30
    starts = np.sort(rng.uniform(0.0, 11.5 * 3600.0, n_sessions))
    cells, t, hits, sess = [], [], [], []
    for c in range(n_cells):
        for s in np.flatnonzero(rng.random(n_sessions) < 0.8):
            k = int(rng.integers(1, 6))
            cells.append(np.full(k, c))
            t.append(starts[s] + np.sort(rng.uniform(0.0, 60.0, k)))
            hits.append((rng.random(k) < p_occ).astype(np.uint8))
            sess.append(np.full(k, s, np.int32))
    if not cells:
        return
    obs = CellObservations.from_sequences(GridGeometry(n_cells, 1, 0.1), np.concatenate(cells),
                                          np.concatenate(t), np.concatenate(hits), np.concatenate(sess))
    res = learn_rates(obs, LearnOptions(method="count"))
    pi = stationary(res.entry_rate, res.exit_rate)
    by_rate = dynamic_cells(res.entry_rate, res.exit_rate, pi, "changed")
    by_count = dynamic_cells(res.entry_rate, res.exit_rate, pi, "changed", transitions=res.transitions)
    np.testing.assert_array_equal(by_count, by_rate)
    assert (res.transitions >= 1).any() or not by_rate.any()

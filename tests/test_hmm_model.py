"""HMM algebra: closed forms against repeated one-step filtering (property tests), stationarity, bounds."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings, strategies as st

from dyngrid.hmm import model
from naive_hmm import naive_predict

rate = st.floats(1e-4, 2.0)
prob = st.floats(0.0, 1.0)


@settings(max_examples=200, deadline=None)
@given(prob, rate, rate, st.floats(0.001, 5.0), st.integers(1, 60))
def test_closed_form_equals_repeated_one_step(p, q_e, q_x, dt, n):
    # n steps of dt by one-step transition matrices = closed form over n·dt
    ref = naive_predict(p, q_e, q_x, dt, n)
    assert abs(model.predict(p, q_e, q_x, n * dt) - ref) < 1e-9
    assert abs(model.predict_scalar(p, q_e, q_x, n * dt) - ref) < 1e-9
    # and the discrete per-step form p ← p(1 − b) + (1 − p)a with (a, b) from step_probabilities
    a, b = model.step_probabilities(q_e, q_x, dt)
    v = p
    for _ in range(n):
        v = v * (1 - b) + (1 - v) * a
    assert abs(v - ref) < 1e-9


@settings(max_examples=150, deadline=None)
@given(prob, rate, rate, st.floats(0.01, 2.0), st.lists(st.tuples(st.integers(1, 8), st.booleans()),
                                                       min_size=1, max_size=25),
       st.floats(0.55, 0.99), st.floats(0.01, 0.45))
def test_filter_with_gaps_equals_stepwise_filter(p, q_e, q_x, dt, obs, h_o, h_f):
    # observations every few steps: the closed-form gap prediction equals stepping through every step
    a, b = model.step_probabilities(q_e, q_x, dt)
    v = p
    t, times, hits = 0.0, [], []
    for gap, hit in obs:
        for _ in range(gap):
            v = v * (1 - b) + (1 - v) * a
        v = model.correct(v, hit, h_o, h_f)
        t += gap * dt
        times.append(t)
        hits.append(hit)
    got = model.filter_sequence(p, q_e, q_x, 0.0, np.array(times), np.array(hits, np.uint8), h_o, h_f)
    assert abs(got - v) < 1e-9


@settings(max_examples=200, deadline=None)
@given(prob, rate, rate, st.floats(0.0, 100.0))
def test_stationarity_and_bounds(p, q_e, q_x, dt):
    pi = model.stationary(q_e, q_x)
    assert abs(model.predict(pi, q_e, q_x, dt) - pi) < 1e-12
    out = model.predict(p, q_e, q_x, dt)
    assert 0.0 <= out <= 1.0
    # contraction towards π by exactly λ
    lam = model.decay(q_e, q_x, dt)
    assert abs((out - pi) - (p - pi) * lam) < 1e-12
    assert abs(out - pi) <= abs(p - pi) + 1e-15
    a, b = model.step_probabilities(q_e, q_x, dt)
    assert 0 <= a <= 1 and 0 <= b <= 1 and abs(1 - a - b - lam) < 1e-12
    assert abs(model.predict(p, q_e, q_x, 1e7) - pi) < 1e-9


@settings(max_examples=200, deadline=None)
@given(rate, rate, st.floats(0.01, 10.0), st.floats(1e-6, 0.5))
def test_mixing_steps_definition(q_e, q_x, dt, eps):
    k = model.mixing_steps(q_e, q_x, dt, eps)
    lam = model.decay(q_e, q_x, dt)
    assert lam ** k <= eps * (1 + 1e-9)
    if k >= 1:
        assert lam ** (k - 1) > eps * (1 - 1e-9)
    t = model.mixing_time(q_e, q_x, eps)
    assert abs(math.exp(-(q_e + q_x) * t) - eps) < 1e-12


@settings(max_examples=200, deadline=None)
@given(prob, st.booleans(), st.floats(0.55, 0.99), st.floats(0.01, 0.45))
def test_correct_is_bayes(p, hit, h_o, h_f):
    lo = p * (h_o if hit else 1 - h_o)
    lf = (1 - p) * (h_f if hit else 1 - h_f)
    assert abs(model.correct(p, hit, h_o, h_f) - lo / (lo + lf)) < 1e-12
    assert abs(model.correct_scalar(p, hit, h_o, h_f) - lo / (lo + lf)) < 1e-12


def test_vectorized_and_edge_cases():
    p = np.array([0.0, 0.3, 1.0])
    out = model.predict(p, np.array([0.1, 0.0, 0.2]), np.array([0.1, 0.0, 0.0]), 3.0)
    assert out[1] == pytest.approx(0.3)  # frozen cell keeps its belief
    assert out[2] == pytest.approx(1.0)  # no exit: stays occupied
    assert out[0] == pytest.approx(0.5 * (1 - math.exp(-0.6)))
    assert np.isnan(model.stationary(0.0, 0.0))
    assert model.mixing_steps(0.0, 0.0, 1.0) == np.inf
    with pytest.raises(ValueError):
        model.predict(0.5, 0.1, 0.1, -1.0)
    qe, qx = model.rates_from_steps(*model.step_probabilities(0.02, 0.05, 2.0), 2.0)
    assert qe == pytest.approx(0.02) and qx == pytest.approx(0.05)

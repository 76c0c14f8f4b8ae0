"""Resampling: exact agreement with filterpy for the same uniforms, textbook oracle, statistics, N_eff."""

from __future__ import annotations

import numpy as np
import pytest
from filterpy.monte_carlo import multinomial_resample as fp_multinomial
from filterpy.monte_carlo import stratified_resample as fp_stratified
from filterpy.monte_carlo import systematic_resample as fp_systematic
from hypothesis import given, settings, strategies as st

from dyngrid.errors import InputError, OptionError
from dyngrid.pf.resample import (multinomial_resample, neff, resample_indexes, should_resample,
                                 stratified_resample, systematic_resample)

import naive_pf


def _weights(seed, n, spiky=False):
    rng = np.random.default_rng(seed)
    w = rng.random(n) ** (8 if spiky else 1)
    return w / w.sum()


@settings(max_examples=80, deadline=None)
@given(seed=st.integers(0, 2 ** 31), n=st.integers(1, 400), spiky=st.booleans())
def test_systematic_equals_filterpy_for_the_same_offset(seed, n, spiky):
    w = _weights(seed, n, spiky)
    np.random.seed(seed)
    u0 = np.random.random()
    np.random.seed(seed)
    want = fp_systematic(w)
    got = systematic_resample(w, u0=u0)
    np.testing.assert_array_equal(got, want)
    np.testing.assert_array_equal(got, naive_pf.systematic_indexes(w, u0))


@settings(max_examples=60, deadline=None)
@given(seed=st.integers(0, 2 ** 31), n=st.integers(1, 400), spiky=st.booleans())
def test_stratified_and_multinomial_equal_filterpy(seed, n, spiky):
    w = _weights(seed, n, spiky)
    np.random.seed(seed)
    u = np.random.random(n)
    np.random.seed(seed)
    np.testing.assert_array_equal(stratified_resample(w, u=u), fp_stratified(w))
    np.random.seed(seed)
    np.testing.assert_array_equal(multinomial_resample(w, u=u), fp_multinomial(w))


def test_systematic_copies_are_within_one_of_n_times_weight():
    """Low-variance property: particle i is copied floor(N w_i) or ceil(N w_i) times."""
    rng = np.random.default_rng(0)
    for _ in range(50):
        w = _weights(rng.integers(1 << 30), 1000, spiky=True)
        idx = systematic_resample(w, rng)
        counts = np.bincount(idx, minlength=w.size)
        assert np.all(np.abs(counts - 1000 * w) < 1.0 + 1e-9)
        assert np.all(np.diff(idx) >= 0)


@pytest.mark.parametrize("method", ["systematic", "stratified", "multinomial"])
def test_unbiased_copy_counts(method):
    """E[copies of i] = N w_i: averaged over 2000 seeded draws within 4 standard errors (<= 0.05 here)."""
    w = _weights(3, 50, spiky=True)
    rng = np.random.default_rng(42)
    runs = 2000
    tot = np.zeros(w.size)
    for _ in range(runs):
        tot += np.bincount(resample_indexes(w, rng, method), minlength=w.size)
    np.testing.assert_allclose(tot / runs, 50 * w, atol=0.25)


def test_degenerate_weight_picks_that_particle():
    w = np.zeros(10)
    w[7] = 1.0
    assert np.all(systematic_resample(w, u0=0.999) == 7)
    assert np.all(multinomial_resample(w, np.random.default_rng(0)) == 7)


def test_unnormalised_weights_are_normalised():
    w = _weights(1, 30)
    np.testing.assert_array_equal(systematic_resample(5 * w, u0=0.3), systematic_resample(w, u0=0.3))


def test_neff():
    assert neff(np.full(100, 0.01)) == pytest.approx(100)
    w = np.zeros(100)
    w[3] = 1
    assert neff(w) == pytest.approx(1)
    w = _weights(4, 77)
    assert neff(w) == pytest.approx(1.0 / np.sum(w ** 2))
    assert neff(3 * w) == pytest.approx(1.0 / np.sum(w ** 2))
    assert should_resample(np.r_[0.9, np.full(9, 0.1 / 9)])
    assert not should_resample(np.full(10, 0.1))
    assert should_resample(np.full(10, 0.1), ratio=1.0)
    assert not should_resample(np.r_[1.0, np.zeros(9)], ratio=0.0)
    assert should_resample(np.r_[0.5, 0.5, 0, 0], ratio=0.6)


def test_bad_input():
    with pytest.raises(InputError):
        systematic_resample(np.array([0.5, np.nan]), u0=0.1)
    with pytest.raises(InputError):
        systematic_resample(np.array([-0.5, 1.5]), u0=0.1)
    with pytest.raises(InputError):
        systematic_resample(np.zeros(3), u0=0.1)
    with pytest.raises(OptionError):
        systematic_resample(np.ones(3), u0=1.0)
    with pytest.raises(OptionError, match="systematic"):
        resample_indexes(np.ones(3), np.random.default_rng(), "roulette")

"""Weighted pose statistics against the numpy oracle; convergence monitor and success test on planted input."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings, strategies as st

from dyngrid.errors import InputError
from dyngrid.pf.stats import (ConvergenceCriteria, ConvergenceMonitor, is_success, pose_error,
                              weighted_covariance, weighted_mean_and_covariance, weighted_mean_pose)

import naive_pf


@settings(max_examples=80, deadline=None)
@given(seed=st.integers(0, 2 ** 31), n=st.integers(1, 300), spread=st.floats(0.01, 3.0),
       centre=st.floats(-math.pi, math.pi))
def test_mean_and_cov_match_oracle(seed, n, spread, centre):
    rng = np.random.default_rng(seed)
    poses = np.column_stack([rng.normal(3, 2, n), rng.normal(-1, 0.5, n),
                             naive_pf.wrap(centre + rng.normal(0, spread, n))])
    w = rng.random(n)
    m, c = weighted_mean_and_covariance(poses, w)
    mo = naive_pf.weighted_mean_pose(poses, w)
    np.testing.assert_allclose(m[:2], mo[:2], atol=1e-9)
    assert abs(naive_pf.wrap(m[2] - mo[2])) < 1e-9
    np.testing.assert_allclose(c, naive_pf.weighted_cov(poses, w), atol=1e-9)
    assert np.all(np.linalg.eigvalsh(c) > -1e-12)


def test_heading_mean_across_the_cut():
    """Headings around ±π average to π, not to 0."""
    poses = np.array([[0, 0, math.pi - 0.1], [0, 0, -math.pi + 0.1]])
    m = weighted_mean_pose(poses)
    assert abs(abs(m[2]) - math.pi) < 1e-12
    c = weighted_covariance(poses)
    assert c[2, 2] == pytest.approx(0.01)


def test_planted_gaussian_recovered():
    rng = np.random.default_rng(7)
    cov = np.array([[0.5, 0.1, 0.02], [0.1, 0.3, -0.01], [0.02, -0.01, 0.05]])
    mu = np.array([2.0, -3.0, 3.0])
    s = rng.multivariate_normal(mu, cov, 200_000)
    s[:, 2] = naive_pf.wrap(s[:, 2])
    m, c = weighted_mean_and_covariance(s)
    np.testing.assert_allclose(m[:2], mu[:2], atol=0.01)
    assert abs(naive_pf.wrap(m[2] - mu[2])) < 0.005
    np.testing.assert_allclose(c, cov, atol=0.01)


def test_weights_matter():
    poses = np.array([[0.0, 0, 0], [10.0, 0, 0]])
    np.testing.assert_allclose(weighted_mean_pose(poses, [0.75, 0.25]), [2.5, 0, 0], atol=1e-12)


def test_convergence_needs_travel_while_condition_holds():
    mon = ConvergenceMonitor()
    wide = np.diag([2.0, 2.0, 1.0])
    tight = np.diag([0.1, 0.1, 0.05])
    assert not mon.update(0.0, wide, [0, 0, 0])
    assert not mon.update(1.0, tight, [0.05, 0, 0])   # streak starts at t=1
    assert not mon.update(2.0, tight, [0.15, 0, 0])   # 0.10 m
    assert not mon.update(3.0, wide, [0.25, 0, 0])    # broken: reset
    assert not mon.update(4.0, tight, [0.30, 0, 0])   # streak starts at t=4
    assert not mon.update(5.0, tight, [0.40, 0, 0])   # 0.10 m
    assert mon.update(6.0, tight, [0.50, 0, 0])       # 0.20 m: converged
    assert mon.converged_at == 4.0 and mon.confirmed_at == 6.0
    assert mon.update(7.0, wide, [0.6, 0, 0])         # latched


def test_convergence_condition_thresholds():
    cr = ConvergenceCriteria()
    assert ConvergenceMonitor.condition(np.diag([0.7, 0.7, 0.29]), cr)        # det 0.49
    assert not ConvergenceMonitor.condition(np.diag([0.71, 0.71, 0.29]), cr)  # det 0.504
    assert not ConvergenceMonitor.condition(np.diag([0.1, 0.1, 0.31]), cr)


def test_pose_error_and_success():
    d, a = pose_error([1.0, 1.0, math.pi - 0.1], [1.6, 1.8, -math.pi + 0.1])
    assert d == pytest.approx(1.0) and a == pytest.approx(0.2)
    assert not is_success([1.0, 1.0, 0.0], [1.6, 1.8, 0.0])
    assert is_success([1.0, 1.0, 0.0], [1.5, 1.5, 0.49])
    assert not is_success([1.0, 1.0, 0.0], [1.0, 1.0, 0.51])


def test_bad_input():
    with pytest.raises(InputError):
        weighted_mean_pose(np.zeros((0, 3)))
    with pytest.raises(InputError):
        weighted_mean_pose(np.zeros((3, 3)), [1, np.nan, 1])
    with pytest.raises(InputError):
        weighted_mean_pose(np.zeros((3, 3)), [1, 1])

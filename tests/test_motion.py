"""Odometry motion model (Probabilistic Robotics Tables 5.5/5.6) against the oracle and analytic moments."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings, strategies as st

from dyngrid.errors import InputError, OptionError
from dyngrid.geometry import ominus, wrap_angle
from dyngrid.motion.odometry import (OdometryMotionConfig, decompose_odometry, motion_model_odometry,
                                     motion_variances, sample_motion_model_odometry)

import naive_pf

finite = st.floats(-50, 50, allow_nan=False)
angle = st.floats(-math.pi, math.pi, allow_nan=False)


@settings(max_examples=60, deadline=None)
@given(x0=finite, y0=finite, t0=angle, dx=st.floats(-3, 3), dy=st.floats(-3, 3), dt=angle,
       seed=st.integers(0, 2 ** 31))
def test_kernel_matches_oracle(x0, y0, t0, dx, dy, dt, seed):
    rng = np.random.default_rng(seed)
    cfg = OdometryMotionConfig(0.1, 0.05, 0.2, 0.01)
    o0 = np.array([x0, y0, t0])
    o1 = np.array([x0 + dx, y0 + dy, float(wrap_angle(t0 + dt))])
    poses = rng.uniform(-10, 10, (7, 3))
    poses[:, 2] = wrap_angle(poses[:, 2])
    normals = rng.standard_normal((7, 3))
    got = sample_motion_model_odometry(poses, o0, o1, cfg, normals=normals)
    want = naive_pf.sample_odometry(poses, o0, o1, cfg.alphas, normals)
    np.testing.assert_allclose(got[:, :2], want[:, :2], atol=1e-9)
    np.testing.assert_allclose(wrap_angle(got[:, 2] - want[:, 2]), 0.0, atol=1e-9)
    assert np.all(got[:, 2] <= math.pi) and np.all(got[:, 2] > -math.pi)


@settings(max_examples=60, deadline=None)
@given(x0=finite, y0=finite, t0=angle, dx=st.floats(-3, 3), dy=st.floats(-3, 3), dt=angle,
       px=finite, py=finite, pt=angle)
def test_noise_free_motion_is_the_odometry_increment(x0, y0, t0, dx, dy, dt, px, py, pt):
    """With alphas = 0 a particle moves by exactly the odometry's relative motion (in its own frame)."""
    cfg = OdometryMotionConfig(0, 0, 0, 0, min_trans=0.0)
    o0 = np.array([x0, y0, t0])
    o1 = np.array([x0 + dx, y0 + dy, float(wrap_angle(t0 + dt))])
    p = np.array([[px, py, pt]])
    out = sample_motion_model_odometry(p, o0, o1, cfg, normals=np.zeros((1, 3)))
    got, want = ominus(p[0], out[0]), ominus(o0, o1)
    np.testing.assert_allclose(got[:2], want[:2], atol=1e-7)
    # headings compared on the circle: a relative turn of exactly ±π may round to either end of (−π, π]
    assert abs(wrap_angle(got[2] - want[2])) < 1e-7


def test_pure_rotation_puts_all_turn_into_rot2():
    r1, tr, r2 = decompose_odometry([1, 2, 0.3], [1.004, 2.0, 1.3])
    assert r1 == 0.0 and tr == pytest.approx(0.004) and r2 == pytest.approx(1.0)


def test_backward_motion_is_not_a_half_turn_in_the_noise():
    v_fwd = motion_variances([0, 0, 0], [1.0, 0, 0])
    v_bwd = motion_variances([0, 0, 0], [-1.0, 0, 0])
    np.testing.assert_allclose(v_fwd, v_bwd, atol=1e-12)


@pytest.mark.parametrize("o1", [(1.0, 0.5, 0.8), (0.3, -0.2, -1.2), (-0.5, 0.0, 0.0)])
def test_sampled_moments_match_the_analytic_ones(o1):
    """Sampled (δrot1, δtrans, δrot2), recovered from the poses, have the odometry's mean and the model's
    variances; 200k samples, tolerance 3 standard errors (plus 2 % on the variance)."""
    # translation noise small enough that a sampled δtrans < 0 (which would flip the recovered heading)
    # is at least 5 standard deviations away
    cfg = OdometryMotionConfig(0.05, 0.02, 0.01, 0.005)
    o0 = np.zeros(3)
    o1 = np.asarray(o1, float)
    n = 200_000
    rng = np.random.default_rng(11)
    start = np.zeros((n, 3))
    out = sample_motion_model_odometry(start, o0, o1, cfg, rng)
    r1_true, tr_true, r2_true = decompose_odometry(o0, o1)
    var = np.array(motion_variances(o0, o1, cfg))
    # recover the sampled components: the translation's heading and length, then the rest of the turn
    trans = np.hypot(out[:, 0], out[:, 1])
    rot1 = np.arctan2(out[:, 1], out[:, 0])
    rot2 = wrap_angle(out[:, 2] - rot1)
    comps = np.stack([wrap_angle(rot1 - r1_true), trans - tr_true, wrap_angle(rot2 - r2_true)], axis=1)
    se = np.sqrt(var / n)
    np.testing.assert_array_less(np.abs(comps.mean(axis=0)), 3 * se + 1e-12)
    np.testing.assert_allclose(comps.var(axis=0), var, rtol=0.02)


def test_density_is_consistent_with_the_sampler():
    """Mean log-density (Table 5.5) of samples (Table 5.6) equals the Gaussian's expected log-density
    −½ Σ (1 + ln 2π var_k) to within 3 % (the book's density uses the hypothesised δ̂ in the variances, not
    the odometry's δ: a small, systematic difference; measured 1.6 % here)."""
    cfg = OdometryMotionConfig(0.01, 0.005, 0.01, 0.005)
    o0 = np.array([2.0, 1.0, 0.4])
    o1 = np.array([2.8, 1.5, 0.9])
    rng = np.random.default_rng(5)
    n = 50_000
    start = np.tile(o0, (n, 1))
    out = sample_motion_model_odometry(start, o0, o1, cfg, rng)
    dens = motion_model_odometry(out, o0, o1, start, cfg)
    var = np.array(motion_variances(o0, o1, cfg))
    expected = -0.5 * np.sum(1.0 + np.log(2 * np.pi * var))
    assert np.mean(np.log(dens)) == pytest.approx(expected, rel=0.03)


def test_density_matches_oracle():
    """Table 5.5 line by line: product of N(δ − δ̂; var(δ̂)) over the three components."""
    cfg = OdometryMotionConfig(0.1, 0.05, 0.2, 0.02)
    o0 = np.array([0.0, 0.0, 0.0])
    o1 = np.array([1.0, 0.2, 0.3])
    rng = np.random.default_rng(1)
    xp = rng.normal(0, 1.0, (50, 3))
    xc = xp + rng.normal(0, 0.5, (50, 3))
    got = motion_model_odometry(xc, o0, o1, xp, cfg)
    d = naive_pf.decompose(o0, o1)
    want = []
    for a, b in zip(xp, xc):
        h = naive_pf.decompose(a, b)
        v = naive_pf.variances(*h, cfg.alphas)
        e = [naive_pf.wrap(d[0] - h[0]), d[1] - h[1], naive_pf.wrap(d[2] - h[2])]
        want.append(np.prod([math.exp(-0.5 * ei ** 2 / vi) / math.sqrt(2 * math.pi * vi) for ei, vi in zip(e, v)]))
    np.testing.assert_allclose(got, want, rtol=1e-9)


def test_same_generator_state_same_particles():
    cfg = OdometryMotionConfig()
    p = np.zeros((100, 3))
    a = sample_motion_model_odometry(p, [0, 0, 0], [1, 0.1, 0.2], cfg, np.random.default_rng(3))
    b = sample_motion_model_odometry(p, [0, 0, 0], [1, 0.1, 0.2], cfg, np.random.default_rng(3))
    c = sample_motion_model_odometry(p, [0, 0, 0], [1, 0.1, 0.2], cfg, np.random.default_rng(4))
    np.testing.assert_array_equal(a, b)
    assert not np.array_equal(a, c)


def test_in_place_update():
    cfg = OdometryMotionConfig()
    p = np.zeros((10, 3))
    q = sample_motion_model_odometry(p, [0, 0, 0], [1, 0, 0], cfg, np.random.default_rng(0), out=p)
    assert q is p and np.all(p[:, 0] != 0)


def test_bad_inputs():
    with pytest.raises(OptionError):
        OdometryMotionConfig(alpha1=-0.1)
    with pytest.raises(InputError, match="odom_curr"):
        sample_motion_model_odometry(np.zeros((2, 3)), [0, 0, 0], [np.nan, 0, 0], rng=np.random.default_rng())
    with pytest.raises(InputError, match="poses"):
        sample_motion_model_odometry(np.zeros((2, 2)), [0, 0, 0], [1, 0, 0], rng=np.random.default_rng())
    with pytest.raises(OptionError):
        sample_motion_model_odometry(np.zeros((2, 3)), [0, 0, 0], [1, 0, 0])

"""SE(2) algebra: group laws (property tests) and angle wrapping."""

import numpy as np
from hypothesis import given, settings, strategies as st

from dyngrid.geometry import inverse, ominus, oplus, quat_from_yaw, wrap_angle, yaw_from_quat

coord = st.floats(-50, 50)
ang = st.floats(-20, 20)
pose = st.tuples(coord, coord, ang).map(np.array)


def _close(a, b):
    d = np.asarray(a) - np.asarray(b)
    d[..., 2] = wrap_angle(d[..., 2])
    assert np.all(np.abs(d) < 1e-7)


@settings(max_examples=200, deadline=None)
@given(pose, pose, pose)
def test_group_laws(a, b, c):
    _close(oplus(oplus(a, b), c), oplus(a, oplus(b, c)))      # associativity
    _close(oplus(a, ominus(a, b)), b)                          # a ⊕ (a ⊖ b) = b
    _close(oplus(a, inverse(a)), np.zeros(3))                  # inverse


@settings(max_examples=200, deadline=None)
@given(st.floats(-1e4, 1e4))
def test_wrap_angle_range_and_equivalence(t):
    w = wrap_angle(t)
    assert -np.pi < w <= np.pi
    assert abs(np.sin(w) - np.sin(t)) < 1e-6 and abs(np.cos(w) - np.cos(t)) < 1e-6


def test_wrap_angle_boundary():
    assert wrap_angle(np.pi) == np.pi and wrap_angle(-np.pi) == np.pi
    assert wrap_angle(3 * np.pi) == np.pi


@settings(max_examples=100, deadline=None)
@given(st.floats(-3.1, 3.1))
def test_quaternion_yaw_round_trip(t):
    assert abs(yaw_from_quat(quat_from_yaw(t)) - t) < 1e-9


def test_the_kernels_wrap_equals_wrap_angle():
    """``wrap_angle_scalar`` (numba kernels) and ``wrap_angle`` give the same bits, the edges included."""
    from dyngrid.geometry import wrap_angle, wrap_angle_scalar

    rng = np.random.default_rng(0)
    vals = np.concatenate([rng.uniform(-50.0, 50.0, 2000), [0.0, np.pi, -np.pi, 3 * np.pi, -3 * np.pi, 1e-300]])
    got = np.array([wrap_angle_scalar(v) for v in vals])
    np.testing.assert_array_equal(got, wrap_angle(vals))
    assert np.all((got > -np.pi) & (got <= np.pi))

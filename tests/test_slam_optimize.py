"""Pose-graph LM back end: Jacobians against finite differences, planted graphs recovered."""

import numpy as np
import pytest

from dyngrid.errors import InputError
from dyngrid.geometry import oplus, ominus
from dyngrid.slam.optimize import _jacobians, dcs_scale, edge_errors, optimize_pose_graph


def _graph(rng, n=60, loops=25):
    inc = np.column_stack([rng.uniform(0.2, 0.6, n - 1), rng.normal(0, 0.1, n - 1), rng.normal(0, 0.3, n - 1)])
    truth = [np.zeros(3)]
    for d in inc:
        truth.append(oplus(truth[-1], d))
    truth = np.array(truth)
    i = list(range(n - 1)); j = list(range(1, n))
    for _ in range(loops):
        a, b = sorted(rng.choice(n, 2, replace=False))
        i.append(a); j.append(b)
    i, j = np.array(i), np.array(j)
    return truth, i, j, ominus(truth[i], truth[j])


def test_jacobians_match_finite_differences():
    rng = np.random.default_rng(0)
    truth, i, j, z = _graph(rng, 10, 5)
    x = truth + rng.normal(0, 0.2, truth.shape)
    A, B = _jacobians(x, i, j, z)
    h = 1e-6
    for k in range(3):
        for e in range(len(i)):
            xp = x.copy(); xp[i[e], k] += h
            xm = x.copy(); xm[i[e], k] -= h
            num = (edge_errors(xp, i[e:e + 1], j[e:e + 1], z[e:e + 1])
                   - edge_errors(xm, i[e:e + 1], j[e:e + 1], z[e:e + 1]))[0] / (2 * h)
            np.testing.assert_allclose(A[e, :, k], num, atol=1e-6)
            xp = x.copy(); xp[j[e], k] += h
            xm = x.copy(); xm[j[e], k] -= h
            num = (edge_errors(xp, i[e:e + 1], j[e:e + 1], z[e:e + 1])
                   - edge_errors(xm, i[e:e + 1], j[e:e + 1], z[e:e + 1]))[0] / (2 * h)
            np.testing.assert_allclose(B[e, :, k], num, atol=1e-6)


@pytest.mark.parametrize("seed", [1, 2, 3])
def test_recovers_planted_graph(seed):
    rng = np.random.default_rng(seed)
    truth, i, j, z = _graph(rng)
    # Start: dead reckoning through corrupted odometry edges (large drift), exact loop measurements.
    n = len(truth)
    odo = z[: n - 1] + rng.normal(0, [0.05, 0.05, 0.05], (n - 1, 3))
    x0 = [truth[0]]
    for d in odo:
        x0.append(oplus(x0[-1], d))
    x0 = np.array(x0)
    info = np.tile(np.diag([100.0, 100.0, 400.0]), (len(i), 1, 1))
    res = optimize_pose_graph(x0, i, j, z, info, max_iter=50, tol=1e-12)
    assert res.cost < 1e-8 * max(res.cost0, 1)
    np.testing.assert_allclose(res.poses[:, :2], truth[:, :2], atol=1e-5)
    np.testing.assert_allclose(np.angle(np.exp(1j * (res.poses[:, 2] - truth[:, 2]))), 0, atol=1e-6)


def test_robust_kernel_limits_an_outlier():
    rng = np.random.default_rng(5)
    truth, i, j, z = _graph(rng, 40, 15)
    z = z.copy()
    z[-1] = oplus(z[-1], [3.0, -2.0, 1.0])  # one wrong loop closure
    info = np.tile(np.diag([100.0, 100.0, 400.0]), (len(i), 1, 1))
    robust = np.zeros(len(i), bool); robust[len(truth) - 1:] = True
    plain = optimize_pose_graph(truth, i, j, z, info)
    rob = optimize_pose_graph(truth, i, j, z, info, robust=robust)
    err_plain = np.abs(plain.poses[:, :2] - truth[:, :2]).max()
    err_rob = np.abs(rob.poses[:, :2] - truth[:, :2]).max()
    assert err_rob < 0.2 * err_plain


def test_bad_edges():
    with pytest.raises(InputError):
        optimize_pose_graph(np.zeros((3, 3)), [0], [5], np.zeros((1, 3)), np.eye(3)[None])


def _dead_reckoned(rng, truth, z_odo, sigma):
    odo = z_odo + rng.normal(0, sigma, z_odo.shape)
    x0 = [truth[0]]
    for d in odo:
        x0.append(oplus(x0[-1], d))
    return np.array(x0), odo


@pytest.mark.parametrize("seed", [11, 12, 13])
def test_dcs_switches_off_a_planted_wrong_closure(seed):
    """Planted truth: noisy odometry (the start is dead reckoning), noisy correct closures and one wrong
    closure (1.5 m, 0.6 rad off).  The oracle is least squares over the graph without the wrong closure.
    Least squares with it bends the map; DCS leaves it with almost no weight, keeps every correct closure at
    full weight and lands on the oracle."""
    rng = np.random.default_rng(seed)
    truth, i, j, z = _graph(rng, 80, 30)
    n = len(truth)
    sig = np.array([0.02, 0.02, 0.01])
    x0, odo = _dead_reckoned(rng, truth, z[: n - 1], sig)
    z = z.copy()
    z[: n - 1] = odo
    z[n - 1:] = z[n - 1:] + rng.normal(0, sig, z[n - 1:].shape)
    wrong = n - 1 + int(np.argmax(j[n - 1:] - i[n - 1:]))  # the longest loop is the wrong one
    info = np.tile(np.diag(1.0 / sig ** 2), (len(i), 1, 1))
    keep = np.ones(len(i), bool); keep[wrong] = False
    oracle = optimize_pose_graph(x0, i[keep], j[keep], z[keep], info[keep], max_iter=50).poses
    assert np.hypot(*(oracle[:, :2] - truth[:, :2]).T).max() < 0.3  # the oracle itself is near the truth
    z[wrong] = oplus(z[wrong], [1.5, -1.0, 0.6])
    loop = np.zeros(len(i), bool); loop[n - 1:] = True
    plain = optimize_pose_graph(x0, i, j, z, info, max_iter=50)
    dcs = optimize_pose_graph(x0, i, j, z, info, robust=loop, kernel="dcs", dcs_phi=9.0, max_iter=50)
    assert np.hypot(*(plain.poses[:, :2] - oracle[:, :2]).T).max() > 0.3
    assert np.hypot(*(dcs.poses[:, :2] - oracle[:, :2]).T).max() < 0.005
    assert dcs.scale[wrong] < 0.01
    assert np.all(dcs.scale[keep & loop] > 0.9)
    assert np.all(dcs.scale[~loop] == 1.0)


def test_dcs_scale_closed_form():
    # σ = min(1, 2Φ/(Φ+χ²)): 1 up to χ² = Φ, 1/2 at χ² = 3Φ, → 2Φ/χ² for large χ²
    np.testing.assert_allclose(dcs_scale([0.0, 1.0, 3.0, 1999.0], 1.0), [1.0, 1.0, 0.5, 0.001])
    with pytest.raises(ValueError):
        optimize_pose_graph(np.zeros((2, 3)), [0], [1], np.zeros((1, 3)), np.eye(3)[None], kernel="huber")

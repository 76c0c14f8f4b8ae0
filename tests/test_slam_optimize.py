"""Pose-graph LM back end: Jacobians against finite differences, planted graphs recovered."""

import numpy as np
import pytest

from dyngrid.errors import InputError
from dyngrid.geometry import oplus, ominus
from dyngrid.slam.optimize import _jacobians, edge_errors, optimize_pose_graph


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

"""SCGP loop-closure verification on planted hypothesis sets (Olson 2005/2009)."""

import numpy as np
import pytest

from dyngrid.errors import InputError
from dyngrid.geometry import oplus, ominus, wrap_angle
from dyngrid.slam.scgp import TrajectoryNoise, consistency_matrix, scgp


def _lap_trajectory(rng, step=0.5, laps=2, w=10.0, h=6.0):
    """Truth: a w×h rectangle driven ``laps`` times, nodes every ``step`` m; estimate: noisy odometry."""
    per = 2 * (w + h)
    s = np.arange(0, laps * per, step)
    u = np.mod(s, per)
    pts, th = [], []
    for v in u:
        if v < w:
            pts.append((v, 0.0)); th.append(0.0)
        elif v < w + h:
            pts.append((w, v - w)); th.append(np.pi / 2)
        elif v < 2 * w + h:
            pts.append((w - (v - w - h), h)); th.append(np.pi)
        else:
            pts.append((0.0, h - (v - 2 * w - h))); th.append(-np.pi / 2)
    truth = np.column_stack([np.array(pts), np.array(th)])
    inc = ominus(truth[:-1], truth[1:])
    inc = inc + np.column_stack([rng.normal(0, 0.02, len(inc)), rng.normal(0, 0.02, len(inc)),
                                 rng.normal(0, 0.005, len(inc))])
    est = [truth[0]]
    for d in inc:
        est.append(oplus(est[-1], d))
    est = np.array(est)
    turn = np.concatenate([[0.0], np.cumsum(np.abs(wrap_angle(np.diff(truth[:, 2]))))])
    return truth, est, s, turn, int(round(per / step))


def _planted(rng, n_true=20, n_wrong_cluster=7, n_wrong_random=13, mutual_cluster=None):
    truth, est, length, turn, lap = _lap_trajectory(rng)
    sig = np.array([0.03, 0.03, 0.01])
    start = int(rng.integers(lap + 2, 2 * lap - n_true - 12))
    b_true = np.arange(start, start + n_true)
    a_true = b_true - lap
    hyps = []
    for a, b in zip(a_true, b_true):
        z = ominus(truth[a], truth[b]) + rng.normal(0, sig)
        hyps.append((a, b, z, True))
    # A consistent wrong cluster: the b-region shifted rigidly by 1.2 m in the world (aliasing).
    phi = rng.uniform(0, 2 * np.pi)
    shift = np.array([1.2 * np.cos(phi), 1.2 * np.sin(phi), 0.0])
    nc = n_wrong_cluster if mutual_cluster is None else mutual_cluster
    bc = rng.choice(b_true, nc, replace=False)
    for b in bc:
        a = b - lap + int(rng.integers(-1, 2))
        z = ominus(truth[a], truth[b] + shift) + rng.normal(0, sig)
        hyps.append((a, b, z, False))
    for _ in range(n_wrong_random):
        b = int(rng.choice(b_true))
        a = b - lap + int(rng.integers(-2, 3))
        off = np.array([rng.uniform(-2, 2), rng.uniform(-2, 2), rng.uniform(-0.6, 0.6)])
        z = oplus(ominus(truth[a], truth[b]), off)
        hyps.append((a, b, z, False))
    a = np.array([h[0] for h in hyps])
    b = np.array([h[1] for h in hyps])
    z = np.array([h[2] for h in hyps])
    truth_flag = np.array([h[3] for h in hyps])
    cov = np.tile(np.diag(sig ** 2 * 4), (len(hyps), 1, 1))
    return a, b, z, cov, est, length, turn, truth_flag


def _oracle_pair(zi, zj, xai, xbi, xaj, xbj):
    """Loop composition with homogeneous matrices (the translation/rotation residual only)."""
    def M(p):
        c, s = np.cos(p[2]), np.sin(p[2])
        return np.array([[c, -s, p[0]], [s, c, p[1]], [0, 0, 1.0]])
    L = M(zi) @ np.linalg.inv(M(xbi)) @ M(xbj) @ np.linalg.inv(M(zj)) @ np.linalg.inv(M(xaj)) @ M(xai)
    return np.array([L[0, 2], L[1, 2], np.arctan2(L[1, 0], L[0, 0])])


def test_consistency_true_pair_is_identity_loop():
    rng = np.random.default_rng(0)
    truth, est, length, turn, lap = _lap_trajectory(rng)
    a = np.array([3, 8]); b = a + lap
    z = ominus(truth[a], truth[b])
    cov = np.tile(np.eye(3) * 1e-4, (2, 1, 1))
    A = consistency_matrix(a, b, z, cov, truth, length, turn)
    assert A[0, 1] == pytest.approx(1.0, abs=1e-9) and A[0, 0] == 1.0
    # A planted 0.5 m error in one hypothesis: the loop residual equals the matrix oracle, A drops.
    z2 = z.copy(); z2[1, 0] += 0.5
    loop = _oracle_pair(z2[0], z2[1], truth[a[0]], truth[b[0]], truth[a[1]], truth[b[1]])
    assert np.hypot(*loop[:2]) == pytest.approx(0.5, abs=1e-9)
    tight = TrajectoryNoise(0.0, 0.0, 1e-4, 1e-6)
    A2 = consistency_matrix(a, b, z2, cov, truth, length, turn, tight)
    assert A2[0, 1] < 1e-6
    # With a conservative trajectory prior over the 2.5 m between the ends the same error is plausible.
    A3 = consistency_matrix(a, b, z2, cov, truth, length, turn, TrajectoryNoise(0.1, 0.0, 0.1, 1e-6))
    assert A3[0, 1] > 0.3


# A conservative dead-reckoning model for the simulated odometry (σ 0.02 m and 0.005 rad per 0.5 m step:
# 8e-4 m²/m and 5e-5 rad²/m), about four to six times its true variance growth, as Olson prescribes.
NOISE = TrajectoryNoise(sigma_t2=0.003, sigma_r2=3e-4, floor_t2=0.003, floor_r2=3e-4)


@pytest.mark.parametrize("trials", [30])
def test_scgp_precision_recall_over_seeded_trials(trials):
    # 200 seeds (1000..1199) give precision 0.9995 and recall 0.987; this runs 30 of them.
    tp = fp = fn = 0
    for seed in range(trials):
        rng = np.random.default_rng(1000 + seed)
        a, b, z, cov, est, length, turn, truth = _planted(rng)
        assert truth.mean() == pytest.approx(0.5)  # 50 % wrong
        A = consistency_matrix(a, b, z, cov, est, length, turn, NOISE)
        res = scgp(A)
        tp += int((res.accepted & truth).sum())
        fp += int((res.accepted & ~truth).sum())
        fn += int((~res.accepted & truth).sum())
    precision = tp / max(tp + fp, 1)
    recall = tp / (tp + fn)
    assert precision >= 0.99, (tp, fp, fn)
    assert recall >= 0.95, (tp, fp, fn)


def test_scgp_rejects_picket_fence():
    """Two equally large, internally consistent but incompatible clusters: λ1 ≈ λ2, reject everything."""
    for seed in range(5):
        rng = np.random.default_rng(200 + seed)
        a, b, z, cov, est, length, turn, truth = _planted(rng, n_true=10, n_wrong_random=0,
                                                          mutual_cluster=10)
        A = consistency_matrix(a, b, z, cov, est, length, turn, NOISE)
        res = scgp(A)
        assert res.ambiguous and not res.accepted.any()
        assert res.lambda1 < 2 * res.lambda2


def test_scgp_small_cases_and_errors():
    r = scgp(np.eye(4))  # four mutually inconsistent hypotheses: ambiguous
    assert r.ambiguous and not r.accepted.any()
    A = np.ones((5, 5)); A[4, :4] = A[:4, 4] = 0.0
    r = scgp(A)
    np.testing.assert_array_equal(r.accepted, [True] * 4 + [False])
    assert r.lambda1 == pytest.approx(4.0) and r.lambda2 == pytest.approx(1.0)
    with pytest.raises(InputError):
        scgp(np.ones((2, 3)))
    with pytest.raises(InputError):
        consistency_matrix([0], [9], np.zeros((1, 3)), np.eye(3)[None], np.zeros((3, 3)), np.zeros(3), np.zeros(3))

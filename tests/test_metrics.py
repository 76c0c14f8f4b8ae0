"""Relation metric (Kümmerle et al. 2009) and ATE against planted errors and a matrix oracle."""

import json

import numpy as np
import pytest
from hypothesis import given, settings, strategies as st

from dyngrid.errors import InputError
from dyngrid.io.relations import read_relations, stamp_to_us, write_relations
from dyngrid.metrics.ate import ate, umeyama_se2
from dyngrid.metrics.relations import relation_error, relation_errors


def _mat(p):
    c, s = np.cos(p[2]), np.sin(p[2])
    return np.array([[c, -s, p[0]], [s, c, p[1]], [0, 0, 1.0]])


def _vec(M):
    return np.array([M[0, 2], M[1, 2], np.arctan2(M[1, 0], M[0, 0])])


def _oracle(poses, pairs, deltas):
    """Plain homogeneous-matrix version of e_ij = δ*_ij ⊖ (x_i ⊖ x_j)."""
    out = []
    for (i, j), d in zip(pairs, deltas):
        est = np.linalg.inv(_mat(poses[i])) @ _mat(poses[j])
        out.append(_vec(np.linalg.inv(_mat(d)) @ est))
    return np.array(out)


def _traj(rng, n=50):
    inc = np.column_stack([rng.uniform(0.1, 0.5, n), rng.normal(0, 0.05, n), rng.normal(0, 0.2, n)])
    poses = [np.zeros(3)]
    for d in inc[1:]:
        poses.append(_vec(_mat(poses[-1]) @ _mat(d)))
    return np.array(poses)


def _write(tmp_path, stamps, pairs, deltas):
    p = tmp_path / "r.relations"
    write_relations(p, [stamps[i] for i, _ in pairs], [stamps[j] for _, j in pairs], deltas)
    return read_relations(p)


def test_stamp_to_us_exact():
    assert stamp_to_us("976052905.167303") == 976052905167303
    assert stamp_to_us("1216.63") == 1216630000
    assert stamp_to_us("0.0000005") == 1
    with pytest.raises(ValueError):
        stamp_to_us("12a.3")


def test_relations_planted_error(tmp_path):
    rng = np.random.default_rng(1)
    truth = _traj(rng)
    t = 1000.0 + np.arange(len(truth)) * 0.2
    stamps = [f"{v:.6f}" for v in t]
    pairs = [(k, k + 1) for k in range(len(truth) - 1)] + [(k, k + 7) for k in range(0, 40, 3)]
    deltas = np.array([_vec(np.linalg.inv(_mat(truth[i])) @ _mat(truth[j])) for i, j in pairs])
    rel = _write(tmp_path, stamps, pairs, deltas)
    res = relation_error(t, truth, rel)
    assert res.n_matched == len(pairs)
    assert res.trans_mean < 1e-5 and res.rot_mean < 1e-3
    # Plant: move pose 10 by 0.3 m sideways in its own frame and rotate pose 20 by 2 degrees.
    est = truth.copy()
    est[10] = _vec(_mat(truth[10]) @ _mat([0.0, 0.3, 0.0]))
    est[20] = _vec(_mat(truth[20]) @ _mat([0.0, 0.0, np.radians(2.0)]))
    err, ok = relation_errors(t, est, rel)
    oracle = _oracle(est, pairs, deltas)
    np.testing.assert_allclose(np.hypot(err[:, 0], err[:, 1]), np.hypot(oracle[:, 0], oracle[:, 1]),
                               atol=2e-6)
    np.testing.assert_allclose(np.abs(err[:, 2]), np.abs(oracle[:, 2]), atol=2e-6)
    res = relation_error(t, est, rel)
    tr = np.hypot(oracle[:, 0], oracle[:, 1])
    rd = np.degrees(np.abs(oracle[:, 2]))
    assert res.trans_mean == pytest.approx(tr.mean(), abs=1e-5)
    assert res.trans_std == pytest.approx(tr.std(), abs=1e-5)
    assert res.trans_sq_mean == pytest.approx((tr ** 2).mean(), abs=1e-5)
    assert res.rot_mean == pytest.approx(rd.mean(), abs=1e-3)
    assert res.rot_sq_std == pytest.approx((rd ** 2).std(), abs=1e-2)
    # Relation (9, 10): translational error exactly the planted 0.3 m.
    k = pairs.index((9, 10))
    assert np.hypot(*err[k, :2]) == pytest.approx(0.3, abs=1e-5)
    k = pairs.index((20, 21))
    assert np.degrees(abs(err[k, 2])) == pytest.approx(2.0, abs=1e-3)


def test_relations_unmatched_and_bad_file(tmp_path):
    rng = np.random.default_rng(2)
    truth = _traj(rng, 10)
    t = 5.0 + np.arange(10) * 0.5
    stamps = [f"{v:.6f}" for v in t]
    rel = _write(tmp_path, stamps, [(0, 1), (1, 2)], np.zeros((2, 3)))
    res = relation_error(t[1:], truth[1:], rel)  # stamp of pose 0 missing
    assert res.n_matched == 1 and res.n_relations == 2
    with pytest.raises(InputError):
        relation_error(t + 10.0, truth, rel)
    bad = tmp_path / "bad.relations"
    bad.write_text("1.0 2.0 0 0 0 0 0 0\n1.0 2.0 0 x 0 0 0 0\n")
    with pytest.raises(InputError) as e:
        read_relations(bad)
    assert e.value.line == 2 and e.value.field == "y"
    bad.write_text("1.0 2.0 0 0 0 0 0\n")
    with pytest.raises(InputError) as e:
        read_relations(bad)
    assert e.value.line == 1


@settings(max_examples=40, deadline=None)
@given(st.floats(-10, 10), st.floats(-10, 10), st.floats(-3.1, 3.1), st.integers(0, 10_000))
def test_umeyama_recovers_planted_transform(tx, ty, phi, seed):
    rng = np.random.default_rng(seed)
    src = rng.uniform(-20, 20, (30, 2))
    c, s = np.cos(phi), np.sin(phi)
    dst = src @ np.array([[c, -s], [s, c]]).T + [tx, ty]
    T = umeyama_se2(src, dst)
    np.testing.assert_allclose(T[:2], [tx, ty], atol=1e-7)
    assert abs(np.angle(np.exp(1j * (T[2] - phi)))) < 1e-9


def test_ate_planted_noise():
    rng = np.random.default_rng(3)
    ref = _traj(rng, 200)
    t = np.arange(200) * 0.1
    T = np.array([3.0, -2.0, 0.7])
    est = np.array([_vec(_mat(T) @ _mat(p)) for p in ref])
    r = ate(t, est, t, ref)
    assert r.rmse < 1e-9 and r.rot_rmse < 1e-6
    inv = _vec(np.linalg.inv(_mat(T)))
    np.testing.assert_allclose(r.alignment, inv, atol=1e-8)
    # Planted noise: ATE equals the noise RMS up to what the alignment can absorb (3 dof over 200 poses).
    noise = rng.normal(0, 0.05, (200, 2))
    est2 = est.copy()
    est2[:, :2] += noise
    r2 = ate(t, est2, t, ref)
    assert r2.rmse == pytest.approx(np.sqrt(np.mean(np.sum(noise ** 2, 1))), rel=0.05)
    assert r2.rmse <= np.sqrt(np.mean(np.sum(noise ** 2, 1))) + 1e-12
    assert json.dumps(r2.as_dict())

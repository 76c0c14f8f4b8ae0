"""Graph SLAM along a featureless hall: where the scan match leaves the pose open (its response is flat along
the hall) the odometry's prediction decides (dyngrid.slam.graph.fuse_degenerate / odometry_prior); where the
scan pins the pose down the match is kept.  Planted truth in, errors against it out."""

import numpy as np
import pytest

from dyngrid.slam.graph import GraphSlamOptions, OdometryModel, fuse_degenerate, graph_slam, odometry_prior
from dyngrid.slam.scanmatch import MatchResult

RES = 0.05
FLOOR = RES ** 2 / 12.0  # the grid's discretisation variance per axis


def _cov(sx, sy, angle=0.0):
    """Translation covariance with spreads sx, sy beyond the floor along axes turned by ``angle``."""
    c, s = np.cos(angle), np.sin(angle)
    R = np.array([[c, -s], [s, c]])
    cov = np.zeros((3, 3))
    cov[:2, :2] = R @ np.diag([sx ** 2, sy ** 2]) @ R.T + np.eye(2) * FLOOR
    cov[2, 2] = 1e-4
    return cov


def test_a_match_the_scan_determines_is_kept_exactly():
    pose, prior = np.array([1.0, 2.0, 0.3]), np.array([1.2, 1.9, 0.25])
    out = fuse_degenerate(pose, _cov(0.0, 0.0), prior, 0.01, RES)
    np.testing.assert_array_equal(out, pose)


@pytest.mark.parametrize("angle", [0.0, 0.7, -2.0])
def test_along_a_hall_the_prior_decides_and_across_it_the_match(angle):
    """Spread e along the hall: the match's weight there is σ²/(σ² + e²) (two Gaussian estimates); across the
    hall (no spread) the match is kept; the heading is the match's."""
    sig, e = 0.01, 0.08
    c, s = np.cos(angle), np.sin(angle)
    along, across = np.array([c, s]), np.array([-s, c])
    prior = np.array([3.0, -1.0, 0.1])
    pose = prior.copy()
    pose[:2] += 0.2 * along + 0.03 * across
    pose[2] = 0.12
    out = fuse_degenerate(pose, _cov(e, 0.0, angle), prior, sig, RES)
    w = sig ** 2 / (sig ** 2 + e ** 2)
    d = out[:2] - prior[:2]
    assert d @ along == pytest.approx(0.2 * w, abs=1e-12)
    assert d @ across == pytest.approx(0.03, abs=1e-12)
    assert out[2] == 0.12


def _match(pose, cov):
    return MatchResult(pose=np.asarray(pose, float), score=0.9, grid_score=0.9, covariance=cov, n_points=100,
                       n_blocks=1, n_coarse=1)


def test_a_reversal_the_scan_sees_is_not_pulled_back_to_the_odometry():
    """The match 0.2 m behind the odometry's guess across a direction the scan determines (χ² far above
    odo_window_sigmas²; odometry σ 8.5 mm a step, as fitted on Intel): the odometry is wrong there (a
    reversal), the match is kept."""
    opt = GraphSlamOptions()
    model = OdometryModel(xy_per_m=0.0, xy_per_rad=0.0, xy0=0.0085, th_per_rad=0.0, th_per_m=0.0, th0=0.0076)
    guess, u = np.array([0.0, 0.0, 0.0]), np.array([0.1, 0.0, 0.0])
    m = _match([-0.2, 0.0, 0.0], _cov(0.0, 0.0))
    assert odometry_prior(m, guess, model, u, opt.inc_window, opt) is None
    # the same offset along a hall (spread 0.1 m there): consistent with the odometry, which decides
    m = _match([-0.2, 0.0, 0.0], _cov(0.1, 0.0))
    out = odometry_prior(m, guess, model, u, opt.inc_window, opt)
    sig2 = 0.0085 ** 2 + FLOOR  # the step's σ and the previous pose's (a grid cell)
    assert out[0] == pytest.approx(-0.2 * sig2 / (sig2 + 0.1 ** 2), abs=1e-12)
    assert abs(out[0]) < 0.01


def test_on_a_loop_the_scans_pin_down_the_fused_matches_are_the_matches():
    """The simulated loop (walls and boxes in every view): nearly every incremental match passes the
    odometry check and is combined with the odometry (383 of 383), and the trajectory's relations error stays
    within 2 mm of the one without the prior (measured 5.0 and 4.9 mm); the report counts the fused scans."""
    import sys
    from pathlib import Path

    sys.path.insert(0, str(Path(__file__).parent))
    from naive_slam import loop_log

    from dyngrid.geometry import ominus
    from dyngrid.slam.graph import consistency_report

    log, truth = loop_log(seed=0)
    opt = GraphSlamOptions()
    res = graph_slam(log, opt)
    off = graph_slam(log, GraphSlamOptions(degenerate_prior=False, degenerate_refine=False))

    def rel_err(est, k=5):
        e = ominus(ominus(truth[:-k], truth[k:]), ominus(est[:-k], est[k:]))
        return np.hypot(e[:, 0], e[:, 1]).mean()

    assert res.stats["inc_fused"] >= 0.9 * (len(log) - 1)
    assert abs(rel_err(res.poses) - rel_err(off.poses)) <= 0.002
    assert rel_err(res.poses) < 0.01
    assert consistency_report(res, log, opt)["incremental_window"]["fused"] == res.stats["inc_fused"]


@pytest.mark.slow
@pytest.mark.data
def test_intel_hall_where_the_robot_turns_on_the_spot(shared_data):
    """Intel, scans 1824-1872 (stamps 976053218-976053227 s): the robot drives along a hall whose far end
    is beyond the matcher's 15 m, stops and turns on the spot (the odometry: σ 8.5 mm a step).  The 7
    relations there within 0.1 m each and 0.05 m on average (without the odometry prior: 0.17 m on average,
    up to 0.35 m), and the log's mean within 0.5 mm of the measured 0.0170 m."""
    from dyngrid.io.carmen import read_scanlog
    from dyngrid.io.relations import read_relations, seconds_to_us
    from dyngrid.metrics.relations import match_stamps, relation_errors

    base = shared_data / "intel-lab/intel"
    log = read_scanlog(f"{base}.clf.bz2")
    rel = read_relations(f"{base}.relations")
    res = graph_slam(log)
    err, ok = relation_errors(log.timestamps, res.poses, rel)
    assert ok.all()
    tr = np.hypot(err[:, 0], err[:, 1])
    ts = seconds_to_us(log.timestamps)
    i, j = match_stamps(rel.t1_us, ts, 1000), match_stamps(rel.t2_us, ts, 1000)
    hall = (i >= 1824) & (j <= 1872) & (i < j)
    assert hall.sum() == 7
    assert tr[hall].max() <= 0.1, tr[hall]
    assert tr[hall].mean() <= 0.05, tr[hall]
    assert tr.mean() <= 0.0175, tr.mean()


# ------------------------------------------------------------------ the odometry check, from the error model
def test_expected_disagreement_is_the_gaussian_box_tail():
    """Closed form against scipy's normal tail and against sampled Gaussian steps (200,000 of them, σ per
    axis as the model says: the fraction outside ±3σ on some axis within 0.1 %)."""
    from scipy.stats import norm

    from dyngrid.slam.graph import expected_disagreement

    for k in (2.0, 3.0, 4.0):
        assert expected_disagreement(k) == pytest.approx(1 - (1 - 2 * norm.sf(k)) ** 3, rel=1e-12)
    rng = np.random.default_rng(0)
    e = rng.normal(0.0, 1.0, (200_000, 3)) * np.array([0.01, 0.01, 0.004])
    out = np.any(np.abs(e) > 3 * np.array([0.01, 0.01, 0.004]), axis=1).mean()
    assert abs(out - expected_disagreement(3.0)) < 0.001
    assert expected_disagreement(3.0) == pytest.approx(0.0081, abs=0.0001)


def test_a_reversal_needs_steps_longer_than_the_models_k_sigma():
    from dyngrid.slam.graph import odometry_disagrees

    model = OdometryModel(xy_per_m=0.1, xy_per_rad=0.0, xy0=0.005, th_per_rad=0.1, th_per_m=0.0, th0=0.005)
    win = (0.25, 0.25, 0.2)
    # 0.1 m forward by the odometry, 0.1 m back by the match: σ = √(0.01² + 0.005²) = 11 mm, 3σ = 34 mm
    assert odometry_disagrees(np.array([-0.1, 0.0, 0.0]), np.array([0.1, 0.0, 0.0]), model, win, 3.0, False) \
        == (True, False)
    # 12 mm steps: σ = √(1.2² + 5²) mm, 3σ = 15 mm: no direction to compare
    assert odometry_disagrees(np.array([-0.012, 0.0, 0.0]), np.array([0.012, 0.0, 0.0]), model, win, 3.0, False) \
        == (False, False)
    # the same steps with a quieter odometry (σ 3 mm: 3σ 9 mm) are a reversal
    quiet = OdometryModel(xy_per_m=0.0, xy_per_rad=0.0, xy0=0.003, th_per_rad=0.0, th_per_m=0.0, th0=0.005)
    assert odometry_disagrees(np.array([-0.012, 0.0, 0.0]), np.array([0.012, 0.0, 0.0]), quiet, win, 3.0, False) \
        == (True, False)
    # a match on its window's edge is a jump
    assert odometry_disagrees(np.array([0.1, 0.0, 0.0]), np.array([0.1, 0.0, 0.0]), model, win, 3.0, True) \
        == (False, True)


def test_the_odometry_is_trusted_while_its_disagreements_are_within_the_models_3_sigma():
    """μ = 0.81 % of the matched scans: at most μ + 3√μ reversals and jumps (Poisson), once μ ≥ 3.  Sampled
    logs whose steps disagree at the model's rate keep the odometry in at least 99 % of 2,000 draws; at four
    times the rate (fr079's 3.3 %) it is dropped in at least 99 %."""
    from dyngrid.slam.graph import MIN_EXPECTED_DISAGREEMENTS, expected_disagreement, odometry_trusted

    f = expected_disagreement(3.0)
    assert MIN_EXPECTED_DISAGREEMENTS == 3.0
    assert odometry_trusted(0, 0, f) and odometry_trusted(20, 300, f)  # μ = 2.4: a burst at the start
    assert not odometry_trusted(20, 400, f)  # μ = 3.2: the bound is 8.6
    mu = f * 1000  # 8.1: the bound is 8.1 + 3 * 2.85 = 16.6
    assert odometry_trusted(16, 1000, f) and not odometry_trusted(17, 1000, f)
    assert mu + 3 * np.sqrt(mu) == pytest.approx(16.6, abs=0.05)
    rng = np.random.default_rng(0)
    n = 2000
    ok = rng.binomial(n, f, 2000)
    assert np.mean([odometry_trusted(k, n, f) for k in ok]) >= 0.99
    bad = rng.binomial(n, 4 * f, 2000)
    assert np.mean([not odometry_trusted(k, n, f) for k in bad]) >= 0.99

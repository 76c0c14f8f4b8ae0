"""The odometry error model graph SLAM estimates from the log, and the incremental search windows it sets:
planted noise in, the fitted σ and the window out."""

import sys
from pathlib import Path

import numpy as np
import pytest

sys.path.insert(0, str(Path(__file__).parent))
from naive_slam import loop_world, scan_log  # noqa: E402

from dyngrid.geometry import ominus  # noqa: E402
from dyngrid.slam.graph import (GraphSlamOptions, OdometryModel, _fit_sigma, estimate_odometry_model,  # noqa: E402
                                graph_slam, incremental_window)
from dyngrid.slam.scanmatch import scan_points  # noqa: E402

STEP = 0.25  # [m] between scans of the simulated loop


def _noisy_loop(alpha, beta, seed=0):
    """One lap of the simulated block; each odometry step's x and y errors have σ = alpha·d and its heading
    error σ = beta·d (d = the step's length)."""
    rng = np.random.default_rng(seed)
    segs = loop_world(seed)
    corners = np.array([(2, 2), (18, 2), (18, 10), (2, 10), (2, 2)], dtype=float)
    pts = []
    for a, b in zip(corners[:-1], corners[1:]):
        n = int(round(np.hypot(*(b - a)) / STEP))
        th = np.arctan2(b[1] - a[1], b[0] - a[0])
        pts += [(*(a + (b - a) * k / n), th) for k in range(n)]
    truth = np.array(pts)
    inc = ominus(truth[:-1], truth[1:])
    d = np.hypot(inc[:, 0], inc[:, 1])[:, None]
    noise = rng.normal(0.0, 1.0, inc.shape) * d * np.array([alpha, alpha, beta])
    return scan_log(segs, truth, inc + noise, rng), truth


def _model(log, opt):
    odo = log.laser_poses("odom")
    pts = [scan_points(log.ranges[k], log.laser.angles, log.laser.max_range, use_range=opt.use_range)
           for k in range(len(log))]
    return estimate_odometry_model(odo, pts, opt)


def test_fit_sigma_recovers_planted_coefficients_despite_outliers():
    rng = np.random.default_rng(3)
    n = 2000
    d, th = rng.uniform(0.0, 1.0, n), rng.uniform(0.0, 0.6, n)
    a, b, c = 0.08, 0.05, 0.01  # σ per metre, per radian, and the floor
    sig = np.sqrt((a * d) ** 2 + (b * th) ** 2 + c ** 2)
    e2 = rng.normal(0.0, 1.0, n) ** 2 * sig ** 2
    bad = rng.choice(n, 60, replace=False)
    e2[bad] = rng.uniform(0.25, 1.0, 60)  # 3 % gross errors (reversals, jumps): 0.5 to 1 m
    coef, kept = _fit_sigma(e2, d, th)
    np.testing.assert_allclose(coef[:2], [a, b], rtol=0.15)
    # the floor is small beside the other terms and poorly determined: check the σ the fit predicts where the
    # motion terms dominate (σ ≥ 3 floors: 15 %) and that the floor stays below 2 planted floors
    fit = np.sqrt((coef[0] * d) ** 2 + (coef[1] * th) ** 2 + coef[2] ** 2)
    big = sig >= 3 * c
    assert big.sum() > n // 2 and np.max(np.abs(fit[big] / sig[big] - 1.0)) < 0.15
    assert coef[2] < 2 * c
    assert n - 60 - 40 <= kept <= n - 60 + 5  # the gross errors are dropped, few good ones with them


@pytest.mark.parametrize("alpha", [0.25, 0.5])
def test_estimated_sigma_and_window_follow_the_planted_noise(alpha):
    """σ_xy of one step estimated within 25 % of the planted α·d; the window is 3σ (≥ the floor)."""
    opt = GraphSlamOptions()
    log, _ = _noisy_loop(alpha, beta=0.3)
    m = _model(log, opt)
    assert m is not None and m.pairs >= 0.8 * m.sampled
    sxy, sth = m.sigma(STEP, 0.0)
    assert abs(sxy - alpha * STEP) <= 0.25 * alpha * STEP, (sxy, alpha * STEP)
    assert abs(sth - 0.3 * STEP) <= 0.25 * 0.3 * STEP, (sth, 0.3 * STEP)
    w = incremental_window(m, np.array([STEP, 0.0, 0.0]), opt)
    np.testing.assert_allclose(w, np.clip([3 * sxy, 3 * sxy, 3 * sth], opt.inc_window, opt.inc_window_max))


def test_window_grows_with_the_planted_noise():
    opt = GraphSlamOptions()
    w = [incremental_window(_model(_noisy_loop(a, beta=a)[0], opt), np.array([STEP, 0.0, 0.0]), opt)
         for a in (0.05, 0.4, 0.7)]
    # quiet odometry: the floor; then wider with the noise, about 3 σ = 3·α·d (25 % tolerance)
    np.testing.assert_allclose(w[0], opt.inc_window)
    for a, wk in zip((0.4, 0.7), w[1:]):
        assert abs(wk[0] - 3 * a * STEP) <= 0.25 * 3 * a * STEP, (a, wk)
        assert abs(wk[2] - 3 * a * STEP) <= 0.25 * 3 * a * STEP, (a, wk)
    assert w[0][0] < w[1][0] < w[2][0] and w[0][2] < w[1][2] < w[2][2]


def test_incremental_window_floor_cap_and_no_model():
    opt = GraphSlamOptions()
    assert incremental_window(None, np.zeros(3), opt) == tuple(opt.inc_window)
    quiet = OdometryModel(0.01, 0.01, 0.001, 0.01, 0.01, 0.001)
    assert incremental_window(quiet, np.array([0.1, 0.0, 0.1]), opt) == tuple(opt.inc_window)
    wild = OdometryModel(5.0, 0.0, 0.0, 5.0, 0.0, 0.0)
    assert incremental_window(wild, np.array([1.0, 0.0, 1.0]), opt) == tuple(opt.inc_window_max)
    m = OdometryModel(0.2, 0.1, 0.0, 0.3, 0.0, 0.0)
    w = incremental_window(m, np.array([2.0, 0.0, 1.0]), opt)  # σ_xy = √(0.4² + 0.1²), σ_θ = 0.3
    np.testing.assert_allclose(w, [3 * np.hypot(0.4, 0.1), 3 * np.hypot(0.4, 0.1), 0.8])


def test_graph_slam_reports_the_model_and_its_windows():
    """With noisy odometry the run widens its windows and still follows the truth (planted, 5 cm RMS)."""
    from dyngrid.metrics.ate import ate

    log, truth = _noisy_loop(0.5, beta=0.3)
    res = graph_slam(log, GraphSlamOptions(loop_closing=False, final_refine=False))
    assert isinstance(res.odometry_model, OdometryModel)
    wm = res.stats["inc_window_mean"]
    sxy, sth = res.odometry_model.sigma(STEP, 0.0)
    assert abs(wm[0] - 3 * sxy) < 0.05 and wm[0] > GraphSlamOptions().inc_window[0]
    assert ate(log.timestamps, res.poses, log.timestamps, truth).rmse < 0.05

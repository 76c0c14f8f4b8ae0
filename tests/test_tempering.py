"""Adaptive tempering of the scan likelihood, contaminated-Gaussian odometry noise, KLD-sampling and the
cluster estimate inside MCL, and the real-log defaults of dyngrid localize."""

import math

import numpy as np
import pytest

from dyngrid.errors import OptionError
from dyngrid.motion.odometry import OdometryMotionConfig, motion_variances, sample_motion_model_odometry
from dyngrid.pf.mcl import MCLConfig, adaptive_tempering_exponent


def _cess(w, ll, beta):
    v = np.exp(beta * (ll - ll.max()))
    return (w @ v) ** 2 / (w @ v ** 2)


@pytest.mark.parametrize("target", [0.3, 0.5, 0.9])
def test_tempering_exponent_meets_the_conditional_ess_target(target):
    rng = np.random.default_rng(0)
    w = rng.random(2000)
    w /= w.sum()
    ll = -rng.gamma(2.0, 200.0, 2000)  # hundreds of nats apart, as 180 beams give
    beta = adaptive_tempering_exponent(w, ll, target)
    assert 0.0 < beta < 1.0
    assert abs(_cess(w, ll, beta) - target) < 1e-5       # on the boundary (bisection to 2^-26)
    assert _cess(w, ll, beta * 1.01) < target            # and the largest such beta


def test_tempering_leaves_a_mild_scan_alone():
    w = np.full(100, 0.01)
    ll = np.linspace(-0.1, 0.0, 100)
    assert adaptive_tempering_exponent(w, ll, 0.9) == 1.0
    ll[:50] = -np.inf  # particles off the map keep weight zero; the rest decide
    assert adaptive_tempering_exponent(w, ll, 0.4) == 1.0


def test_contaminated_motion_noise_has_the_planted_mixture():
    # alpha2 = 0: a straight step has no rotation noise, so x − 1 is the translation noise itself
    cfg = OdometryMotionConfig(0.1, 0.0, 0.1, 0.1, outlier_fraction=0.2, outlier_scale=4.0)
    o0, o1 = np.zeros(3), np.array([1.0, 0.0, 0.0])
    n = 200000
    poses = np.zeros((n, 3))
    out = sample_motion_model_odometry(poses, o0, o1, cfg, np.random.default_rng(3))
    _, vt, _ = motion_variances(o0, o1, cfg)
    dx = out[:, 0] - 1.0
    # variance of the mixture: (1 - eps) vt + eps K^2 vt
    expect = (0.8 + 0.2 * 16.0) * vt
    assert abs(dx.var() / expect - 1.0) < 0.03
    # the fraction beyond 3 sigma of the narrow part: eps P(|N(0, K^2)| > 3) + (1 - eps) P(|N| > 3)
    from scipy.stats import norm

    frac = np.mean(np.abs(dx) > 3 * math.sqrt(vt))
    want = 0.2 * 2 * norm.sf(3 / 4.0) + 0.8 * 2 * norm.sf(3.0)
    assert abs(frac - want) < 4 * math.sqrt(want * (1 - want) / n)


def test_contamination_off_is_table_5_6():
    a = sample_motion_model_odometry(np.zeros((50, 3)), np.zeros(3), np.array([0.5, 0.1, 0.2]),
                                     OdometryMotionConfig(), np.random.default_rng(1))
    b = sample_motion_model_odometry(np.zeros((50, 3)), np.zeros(3), np.array([0.5, 0.1, 0.2]),
                                     OdometryMotionConfig(outlier_fraction=0.0), np.random.default_rng(1))
    assert np.array_equal(a, b)
    with pytest.raises(OptionError, match="outlier_scale"):
        OdometryMotionConfig(outlier_fraction=0.1, outlier_scale=0.5)


def _corridor_filter(config, seed=0):
    """MCL on the procedural office map with a planted sensor: log-likelihood −(distance to a pose)²/σ²."""
    from dyngrid.pf.bench import office_map
    from dyngrid.pf.mcl import MCL

    truth = np.array([5.0, 9.9, 0.0])

    def weigher(laser_poses, ranges, angles, weights):
        d2 = (laser_poses[:, 0] - truth[0]) ** 2 + (laser_poses[:, 1] - truth[1]) ** 2
        return -d2 / 0.01

    mcl = MCL(office_map(), weigher, np.zeros(1), config=config, rng=np.random.default_rng(seed))
    return mcl, truth


def test_kld_sampling_shrinks_a_concentrated_set():
    from dyngrid.pf.kld import KLDConfig, kld_sample_count

    kld = KLDConfig(n_min=100, n_max=5000)
    mcl, truth = _corridor_filter(MCLConfig(kld=kld, resample_ratio=1.0, update_min_d=0.0, update_min_a=0.0))
    mcl.init_gaussian(truth, np.diag([4.0, 4.0, 1.0]))
    assert mcl.particles.shape[0] == 5000  # starts at max_particles, as AMCL
    odom = np.zeros(3)
    for _ in range(5):
        mcl.update(odom, np.zeros(1))
    n = mcl.particles.shape[0]
    assert 100 <= n < 5000 and mcl.weights.shape == (n,)
    from dyngrid.pf.kld import pose_bins

    k = np.unique(pose_bins(mcl.particles, kld.bin_xy, kld.bin_theta), axis=0).shape[0]
    assert n <= kld_sample_count(k + 1, kld.epsilon, kld.z, kld.n_min, kld.n_max) + 1
    assert np.hypot(*(mcl.mean[:2] - truth[:2])) < 0.2


def test_mcl_reports_the_heaviest_cluster():
    mcl, _ = _corridor_filter(MCLConfig(particles=1000, estimate="cluster"))
    rng = np.random.default_rng(5)
    a = np.column_stack([rng.normal(3.0, 0.05, 600), rng.normal(9.9, 0.05, 600), rng.normal(0, 0.02, 600)])
    b = np.column_stack([rng.normal(20.0, 0.05, 400), rng.normal(9.9, 0.05, 400), rng.normal(0, 0.02, 400)])
    mcl.particles[:] = np.vstack([a, b])
    mcl.weights[:] = np.r_[np.full(600, 0.4 / 600), np.full(400, 0.6 / 400)]
    mcl._estimate()
    assert abs(mcl.mean[0] - b[:, 0].mean()) < 1e-9  # the lighter count but heavier weight wins
    mcl2, _ = _corridor_filter(MCLConfig(particles=1000))
    mcl2.particles[:], mcl2.weights[:] = mcl.particles, mcl.weights
    mcl2._estimate()
    assert abs(mcl2.mean[0] - (0.4 * a[:, 0].mean() + 0.6 * b[:, 0].mean())) < 1e-9  # between the modes


def test_new_mcl_options_are_checked():
    with pytest.raises(OptionError, match="ess_target"):
        MCLConfig(ess_target=1.0)
    with pytest.raises(OptionError, match="estimate"):
        MCLConfig(estimate="median")


def test_default_tempering_follows_the_logs_step():
    from dyngrid.pf import defaults

    t = np.arange(200)
    dense = np.column_stack([0.05 * t, np.zeros(200), np.zeros(200)])   # 5 cm between scans
    sparse = np.column_stack([0.8 * t, np.zeros(200), np.zeros(200)])   # 80 cm between scans
    assert abs(defaults.median_step(dense) - 0.05) < 1e-12
    assert defaults.ess_target_for(dense) == defaults.ESS_TARGET
    assert defaults.ess_target_for(sparse) == 0.0
    assert defaults.default_config(odom=sparse).ess_target == 0.0
    assert defaults.default_config(mode="global").particles == defaults.PARTICLES_GLOBAL


def test_small_calls_run_on_one_thread_and_restore_the_count():
    import numba

    from dyngrid.config import PARALLEL_MIN_WORK, threads_for

    before = numba.get_num_threads()
    with threads_for(PARALLEL_MIN_WORK - 1):
        assert numba.get_num_threads() == 1
    assert numba.get_num_threads() == before


def test_larger_calls_run_on_the_setting_their_size_class_timed_faster():
    """A size class tries all threads, then one, then keeps the faster, retrying the other every
    RETRY_EVERY calls; a machine that turns busy (the parallel call slows down) is followed."""
    import numba

    import dyngrid.config as C

    if numba.config.NUMBA_NUM_THREADS < 2:
        pytest.skip("one core: nothing to choose")
    numba.set_num_threads(numba.config.NUMBA_NUM_THREADS)
    all_threads = numba.get_num_threads()
    work = 3 * C.PARALLEL_MIN_WORK + 17
    C._CHOICES.pop(work.bit_length(), None)
    cost = {1: 2.0, all_threads: 1.0}  # seconds per call of each thread count: parallel is faster
    now = [0.0]

    def run():
        with C.threads_for(work, clock=lambda: now[0]):
            n = numba.get_num_threads()
            now[0] += cost[n]
        assert numba.get_num_threads() == all_threads
        return n

    seen = [run() for _ in range(2 * C.RETRY_EVERY)]
    assert seen[:2] == [all_threads, 1]  # the two trials
    assert seen[2:].count(all_threads) == len(seen) - 2 - seen[2:].count(1)
    assert seen[2:].count(1) == 2  # the retries of the slower setting
    cost[all_threads] = 10.0  # the machine turns busy: the parallel region waits for its thread
    later = [run() for _ in range(2 * C.RETRY_EVERY)]
    first_one = later.index(1)  # parallel until its next timed trial shows it slower, then one thread...
    assert first_one < C.RETRY_EVERY
    tail = later[first_one:]
    assert tail.count(all_threads) == len(tail) - tail.count(1) <= len(tail) // C.RETRY_EVERY + 1  # ...bar retries


def test_localize_records_its_ray_casting_of_unknown_cells(tmp_path):
    """mcl's default casts rays to the first unknown cell (as AMCL); rbpf-hmm keeps the paper's free passage."""
    import dataclasses
    import json
    import sys

    sys.path.insert(0, str(__import__("pathlib").Path(__file__).parent))
    import naive_pf

    from dyngrid.cli.main import main
    from dyngrid.io.carmen import write_scanlog
    from dyngrid.io.mapserver import save_map

    gm = naive_pf.world_map()
    save_map(gm, tmp_path / "m.yaml")
    log, truth = naive_pf.simulate(gm, n_steps=40, seed=2)
    write_scanlog(tmp_path / "r.log", dataclasses.replace(log, true_pose=truth))
    assert main(["localize", str(tmp_path / "r.log"), "--map", str(tmp_path / "m.yaml"), "--particles", "200",
                 "--out", str(tmp_path / "t.tum"), "--stats", str(tmp_path / "s.json")]) == 0
    cfg = json.loads((tmp_path / "s.json").read_text())["config"]
    assert cfg["sensor"]["raycast_unknown_occupied"] is True and cfg["beams"] <= 60
    from dyngrid.pf.defaults import ESS_TARGET

    assert cfg["ess_target"] in (0.0, ESS_TARGET) and cfg["estimate"] == "cluster"

"""MCL (Table 8.2) on a planted synthetic world: tracking and global localization over seeded trials,
initialisation, the update rule, log-space normalisation, reproducibility, methods and beam rejection."""

from __future__ import annotations

import math

import numpy as np
import pytest

from dyngrid.errors import OptionError
from dyngrid.geometry import wrap_angle
from dyngrid.grid.raycast import RayCaster
from dyngrid.motion.odometry import OdometryMotionConfig
from dyngrid.pf.mcl import MCL, MCLConfig
from dyngrid.methods import get_method, make_localizer, method_names
from dyngrid.pf.methods import RejectionWeigher
from dyngrid.io.reference import match_reference
from dyngrid.pf.runner import run_localizer
from dyngrid.sensors.beam import subsample_beams

import naive_pf

MAX_RANGE = naive_pf.MAX_RANGE
world_map = naive_pf.world_map
simulate = naive_pf.simulate


@pytest.fixture(scope="module")
def gm():
    return world_map()


@pytest.fixture(scope="module")
def sim(gm):
    return simulate(gm)


def _mcl(gm, log, n, seed, beams=60, sensor=None, cfg=None, motion=None):
    idx = subsample_beams(log.num_beams, beams)
    sensor = sensor or naive_pf.NaiveBZSensor(RayCaster(gm, max_range=MAX_RANGE), sigma=0.2)
    cfg = cfg or MCLConfig(particles=n, update_min_d=0.0, update_min_a=0.0)
    motion = motion or OdometryMotionConfig(0.1, 0.1, 0.1, 0.05)
    return MCL(gm, sensor, log.laser.angles[idx], log.laser.offset, motion, cfg,
               np.random.default_rng(seed)), idx


@pytest.mark.parametrize("seed", [1, 2, 3])
def test_tracking_follows_planted_truth(gm, sim, seed):
    log, truth = sim
    mcl, idx = _mcl(gm, log, 300, seed)
    res = run_localizer(mcl, log, mode="tracking", init_pose=truth[0], reference=truth, beam_index=idx)
    st = res.stats
    assert st["rmse_m"] < 0.15 and st["max_error_m"] < 0.5 and st["success"] and not st["diverged"]
    assert st["updates"] == len(log) and st["particles"] == 300 and st["beams"] == idx.size


@pytest.mark.parametrize("seed", [4, 5])
def test_global_localization_converges_to_truth(gm, sim, seed):
    log, truth = sim
    mcl, idx = _mcl(gm, log, 4000, seed, beams=30)
    res = run_localizer(mcl, log, mode="global", reference=truth, beam_index=idx)
    st = res.stats
    assert st["converged"] and st["success"]
    assert st["final_error_m"] < 0.3 and st["final_error_rad"] < 0.1


def test_same_seed_same_trajectory(gm, sim):
    log, truth = sim
    runs = []
    for seed in (9, 9, 10):
        mcl, idx = _mcl(gm, log, 100, seed, beams=20)
        runs.append(run_localizer(mcl, log, mode="tracking", init_pose=truth[0], beam_index=idx).poses)
    np.testing.assert_array_equal(runs[0], runs[1])
    assert not np.array_equal(runs[0], runs[2])


def test_uniform_init_over_free_cells(gm):
    mcl = MCL(gm, lambda *a: np.zeros(20000), np.zeros(1), config=MCLConfig(particles=20000),
              rng=np.random.default_rng(0))
    mcl.init_uniform()
    ix, iy = gm.world_to_cell(mcl.particles[:, :2])
    assert np.all(gm.free_mask()[iy, ix])
    # each free cell equally likely: counts per free-cell block ~ proportional to free area
    left = mcl.particles[:, 0] < 6.0
    frac_free_left = gm.free_mask()[:, :60].sum() / gm.free_mask().sum()
    assert abs(left.mean() - frac_free_left) < 4 * math.sqrt(0.25 / 20000)
    h = np.histogram(mcl.particles[:, 2], bins=8, range=(-math.pi, math.pi))[0]
    assert np.all(np.abs(h - 2500) < 4 * math.sqrt(2500))


def test_gaussian_init_moments(gm):
    mcl = MCL(gm, lambda *a: 0, np.zeros(1), config=MCLConfig(particles=50000), rng=np.random.default_rng(1))
    mcl.init_gaussian([3.0, 4.0, 3.0])
    np.testing.assert_allclose(mcl.mean[:2], [3, 4], atol=0.02)
    np.testing.assert_allclose(np.diag(mcl.cov)[:2], [1.0, 1.0], rtol=0.03)
    assert abs(wrap_angle(mcl.mean[2] - 3.0)) < 0.02
    assert np.all(np.abs(mcl.particles[:, 2]) <= math.pi)


def test_update_only_after_motion(gm):
    calls = []

    def weigher(lp, r, a, w):
        calls.append(1)
        return np.zeros(lp.shape[0])

    cfg = MCLConfig(particles=10, update_min_d=0.2, update_min_a=0.5)
    mcl = MCL(gm, weigher, np.zeros(1), config=cfg, rng=np.random.default_rng(0))
    mcl.init_gaussian([5, 5, 0])
    assert mcl.update([0, 0, 0], [1.0]).updated          # first scan always
    assert not mcl.update([0.1, 0, 0], [1.0]).updated
    assert not mcl.update([0.15, 0, 0.4], [1.0]).updated
    assert mcl.update([0.2, 0, 0], [1.0]).updated         # 0.2 m since the last update
    assert mcl.update([0.2, 0, 0.5], [1.0]).updated       # 0.5 rad
    assert mcl.update([0.2, 0, 0.5 - 2 * math.pi + 0.6], [1.0]).updated  # wraps: 0.6 rad
    assert len(calls) == 4 and mcl.updates == 4
    every = MCL(gm, weigher, np.zeros(1), config=MCLConfig(particles=10, update_min_d=0, update_min_a=0),
                rng=np.random.default_rng(0))
    every.init_gaussian([5, 5, 0])
    assert all(every.update([0, 0, 0], [1.0]).updated for _ in range(3))


def test_log_space_normalisation_survives_huge_log_likelihoods(gm):
    ll = np.array([-1e6, -1e6 + 1.0, -1e6 + 3.0, -np.inf])
    mcl = MCL(gm, lambda *a: ll, np.zeros(1), config=MCLConfig(particles=4, resample_ratio=0.0),
              rng=np.random.default_rng(0))
    mcl.init_gaussian([5, 5, 0])
    mcl.update([0, 0, 0], [1.0])
    want = np.exp(ll - ll.max())
    np.testing.assert_allclose(mcl.weights, want / want.sum(), rtol=1e-12)
    mcl2 = MCL(gm, lambda *a: np.full(4, -np.inf), np.zeros(1), config=MCLConfig(particles=4),
               rng=np.random.default_rng(0))
    mcl2.init_gaussian([5, 5, 0])
    mcl2.update([0, 0, 0], [1.0])
    np.testing.assert_allclose(mcl2.weights, 0.25)


def test_resampling_follows_neff(gm):
    n = 100
    peaked = np.full(n, -50.0)
    peaked[:3] = 0.0
    mcl = MCL(gm, lambda *a: peaked, np.zeros(1), config=MCLConfig(particles=n, update_min_d=0,
                                                                        update_min_a=0),
              rng=np.random.default_rng(0))
    mcl.init_gaussian([5, 5, 0])
    keep = mcl.particles[:3].copy()
    info = mcl.update([0, 0, 0], [1.0])
    assert info.resampled and info.neff == pytest.approx(3.0, rel=1e-6)
    assert {tuple(p) for p in mcl.particles} <= {tuple(p) for p in keep}
    flat = MCL(gm, lambda *a: np.zeros(n), np.zeros(1), config=MCLConfig(particles=n),
               rng=np.random.default_rng(0))
    flat.init_gaussian([5, 5, 0])
    assert not flat.update([0, 0, 0], [1.0]).resampled


def test_methods_registry(gm, sim):
    assert {"mcl", "static-robust", "static-rejection"} <= set(method_names())
    with pytest.raises(OptionError, match="static-rejection"):
        get_method("amcl-classic")
    log, truth = sim
    sensor = naive_pf.NaiveBZSensor(RayCaster(gm, max_range=MAX_RANGE))
    for name in ("mcl", "static-robust", "static-rejection"):
        loc = make_localizer(name, gm, log.laser, angles=log.laser.angles, config=MCLConfig(particles=50),
                             motion=OdometryMotionConfig(), rng=np.random.default_rng(0), sensor=sensor)
        loc.init_gaussian(truth[0])
        assert loc.update(log.odom[0], log.ranges[0]).updated


def test_rejection_drops_beams_on_unmapped_obstacle(gm):
    """A planted 1 m × 1 m object absent from the map: the beams that hit it are rejected, the others kept,
    and tracking stays on the truth."""
    obstacle = (slice(40, 50), slice(60, 70))   # x 6–7 m, y 4–5 m
    log, truth = simulate(gm, obstacle=obstacle, seed=3)
    caster = RayCaster(gm, max_range=MAX_RANGE)
    sensor = naive_pf.NaiveBZSensor(caster, sigma=0.2)
    weigher = RejectionWeigher(sensor, caster, delta=0.3, reject_prob=0.5)
    # beams that hit the object in the true world: their reading is much shorter than the map's
    i = 20  # at (6.1, 2.3), heading east: the object is in view
    zmap = caster.cast(truth[i:i + 1], log.laser.angles)[0]
    on_obj = log.ranges[i] < zmap - 0.3
    mask = weigher.beam_mask(caster.cast(truth[i:i + 1], log.laser.angles), log.ranges[i], [1.0])
    np.testing.assert_array_equal(mask, ~on_obj)
    assert on_obj.sum() > 5
    mcl = MCL(gm, weigher, log.laser.angles, config=MCLConfig(particles=300, update_min_d=0, update_min_a=0),
              motion=OdometryMotionConfig(0.1, 0.1, 0.1, 0.05), rng=np.random.default_rng(2))
    res = run_localizer(mcl, log, mode="tracking", init_pose=truth[0], reference=truth)
    assert res.stats["rmse_m"] < 0.15
    assert max(weigher.rejected_fraction) > 0.03


def test_match_reference_uses_logger_clock(sim):
    log, truth = sim
    # a "corrected log": every 3rd scan, stamped with the logger clock at 6 significant digits
    sel = np.arange(0, len(log), 3)
    ref_t = np.array([float(f"{t:.6g}") for t in log.logger_timestamps[sel]])
    ref = match_reference(log, ref_t, truth[sel])
    have = np.all(np.isfinite(ref), axis=1)
    np.testing.assert_array_equal(np.flatnonzero(have), sel)
    np.testing.assert_array_equal(ref[sel], truth[sel])


def test_likelihood_scale_tempers_the_weights(gm):
    ll = np.array([0.0, -2.0, -4.0, -8.0])
    mcl = MCL(gm, lambda *a: ll, np.zeros(1),
              config=MCLConfig(particles=4, resample_ratio=0.0, likelihood_scale=0.25),
              rng=np.random.default_rng(0))
    mcl.init_gaussian([5, 5, 0])
    mcl.update([0, 0, 0], [1.0])
    want = np.exp(0.25 * ll)
    np.testing.assert_allclose(mcl.weights, want / want.sum(), rtol=1e-12)
    with pytest.raises(OptionError):
        MCLConfig(likelihood_scale=0.0)


def test_recovery_config_is_checked():
    MCLConfig(recovery_alpha_slow=0.001, recovery_alpha_fast=0.1)
    assert not MCLConfig().recovery
    for slow, fast in ((0.1, 0.001), (0.0, 0.1), (0.1, 0.1), (0.01, 1.5), (-0.1, 0.2)):
        with pytest.raises(OptionError, match="recovery"):
            MCLConfig(recovery_alpha_slow=slow, recovery_alpha_fast=fast)


def test_recovery_averages_follow_table_8_3(gm):
    """w_slow, w_fast (PR Table 8.3 lines 9-10, first value as the start) from the scans' mean likelihoods,
    injection probability max(0, 1 - w_fast/w_slow), recomputed in linear space; off: no random draws."""
    seq = iter([-1.0, -0.5, -3.0, -2.5, -0.2, -4.0])
    lls = []

    def weigher(laser_poses, ranges, angles, weights):
        v = next(seq)
        ll = np.array([v, v - 1.0, v - 2.0])
        lls.append((ll, weights.copy()))
        return ll

    cfg = MCLConfig(particles=3, resample_ratio=0.0, update_min_d=0.0, update_min_a=0.0,
                    recovery_alpha_slow=0.05, recovery_alpha_fast=0.5)
    mcl = MCL(gm, weigher, np.zeros(1), config=cfg, rng=np.random.default_rng(0))
    mcl.init_gaussian([5, 5, 0], np.diag([0.01, 0.01, 0.01]))
    ws = wf = None
    probs = []
    for k in range(6):
        mcl.update([0.1 * k, 0, 0], [1.0])
        ll, w_prev = lls[-1]
        w_avg = float(np.sum(w_prev * np.exp(ll)))
        ws = w_avg if ws is None else ws + 0.05 * (w_avg - ws)
        wf = w_avg if wf is None else wf + 0.5 * (w_avg - wf)
        assert mcl.injection_probability() == pytest.approx(max(0.0, 1.0 - wf / ws), abs=1e-12)
        probs.append(mcl.injection_probability())
    # two bad scans (-3, -2.5) after good ones pull w_fast under w_slow; a good one (-0.2) lifts it above
    assert probs[3] > 0.2 and probs[4] == 0.0
    # off: the same filter draws exactly the random numbers it drew before recovery existed
    a = MCL(gm, lambda *x: np.zeros(3), np.zeros(1), config=MCLConfig(particles=3, resample_ratio=1.0),
            rng=np.random.default_rng(4))
    a.init_gaussian([5, 5, 0])
    a.update([0, 0, 0], [1.0])
    rng = np.random.default_rng(4)
    rng.standard_normal((3, 3))
    from dyngrid.pf.resample import resample_indexes

    resample_indexes(np.full(3, 1 / 3), rng, "systematic")
    assert a.rng.random() == rng.random() and a.injected == 0


@pytest.mark.parametrize("seed", [1, 2, 3])
def test_recovery_relocalizes_a_kidnapped_robot(gm, sim, seed):
    """PR Sec. 8.3.5: started tightly 6.7 m / 2 rad from the truth, plain MCL never recovers; augmented MCL
    injects uniform particles when the scans stop fitting and ends on the truth (fast rates 0.01 / 0.3 for
    this 120-scan log).  Started right, with AMCL's suggested 0.001 / 0.1, it tracks as plain MCL does."""
    log, truth = sim
    wrong = truth[0] + np.array([5.0, 4.0, 2.0])
    cov = np.diag([0.01, 0.01, 0.01])
    out = {}
    for rec in ((0.0, 0.0), (0.01, 0.3)):
        cfg = MCLConfig(particles=2000, update_min_d=0.0, update_min_a=0.0, recovery_alpha_slow=rec[0],
                        recovery_alpha_fast=rec[1])
        mcl, idx = _mcl(gm, log, 2000, seed, beams=30, cfg=cfg)
        res = run_localizer(mcl, log, mode="tracking", init_pose=wrong, init_cov=cov, reference=truth,
                            beam_index=idx)
        out[rec] = (res.stats["final_error_m"], mcl.injected)
    assert out[(0.0, 0.0)][0] > 2.0 and out[(0.0, 0.0)][1] == 0
    assert out[(0.01, 0.3)][0] < 0.2 and out[(0.01, 0.3)][1] > 0
    cfg = MCLConfig(particles=300, update_min_d=0.0, update_min_a=0.0, recovery_alpha_slow=0.001,
                    recovery_alpha_fast=0.1)
    mcl, idx = _mcl(gm, log, 300, seed, cfg=cfg)
    st = run_localizer(mcl, log, mode="tracking", init_pose=truth[0], reference=truth, beam_index=idx).stats
    assert st["rmse_m"] < 0.15 and st["success"]


# ----------------------------------------------------------------------------- real data (slow)
INTEL_TRACKING = ["--method", "mcl", "--mode", "tracking", "--particles", "500", "--beams", "60",
                  "--alphas", "0.2,0.05,0.02,0.05", "--init-cov", "0.01,0.01,0.01", "--seed", "1"]


@pytest.fixture(scope="module")
def intel_map(shared_data, tmp_path_factory):
    from dyngrid.io.carmen import read_scanlog
    from dyngrid.io.mapserver import save_map
    from dyngrid.mapping.occupancy import MappingOptions, build_occupancy_map

    corrected = read_scanlog(shared_data / "intel-lab" / "intel-corrected.log.gz")
    gm = build_occupancy_map(corrected, "pose", MappingOptions(resolution=0.05))
    path = tmp_path_factory.mktemp("intel") / "intel.yaml"
    save_map(gm, path)
    return path


def _localize_intel(shared_data, intel_map, tmp_path, args):
    import json

    from dyngrid.cli.main import main

    d = shared_data / "intel-lab"
    rc = main(["localize", str(d / "intel.clf.bz2"), "--map", str(intel_map), "--reference",
               str(d / "intel-corrected.log.gz"), "--out", str(tmp_path / "t.tum"), "--stats",
               str(tmp_path / "s.json"), *args])
    assert rc == 0
    return json.loads((tmp_path / "s.json").read_text())


@pytest.mark.slow
@pytest.mark.data
def test_intel_tracking_within_30cm_rms(shared_data, intel_map, tmp_path):
    """Issue 2: tracking the raw Intel log with 500 particles from the first corrected pose stays within
    0.3 m RMS of the 910 corrected poses and never diverges (no corrected pose 1 m / 0.5 rad away)."""
    st = _localize_intel(shared_data, intel_map, tmp_path, INTEL_TRACKING)
    assert st["reference_poses"] == 910
    assert st["rmse_m"] <= 0.3 and not st["diverged"] and st["success"]


@pytest.mark.slow
@pytest.mark.data
def test_intel_global_localization_converges(shared_data, intel_map, tmp_path):
    """Issue 2: global localization with 10,000 particles converges to within 1 m / 0.5 rad of the corrected
    poses.  One seeded run from scan 300 (the robot driving) with the likelihood tempered to p^0.02; MCL
    global localization does not succeed for every seed (the README gives the rate over seeds 1-5)."""
    st = _localize_intel(shared_data, intel_map, tmp_path, [
        "--method", "mcl", "--mode", "global", "--particles", "10000", "--beams", "30", "--seed", "2",
        "--start", "300", "--stop", "900", "--likelihood-scale", "0.02", "--alphas", "0.2,0.05,0.02,0.05"])
    assert st["converged"] and st["success"]
    assert st["final_error_m"] < 1.0 and st["final_error_rad"] < 0.5 and st["max_error_m"] < 1.0


@pytest.mark.slow
@pytest.mark.data
def test_intel_global_localization_recovers_with_augmented_mcl(shared_data, intel_map, tmp_path):
    """Seed 3 locks plain MCL onto a look-alike 19 m away (README); augmented MCL (AMCL's suggested rates
    0.001 / 0.1) injects particles when the scans stop fitting and ends within 1 m / 0.5 rad."""
    st = _localize_intel(shared_data, intel_map, tmp_path, [
        "--method", "mcl", "--mode", "global", "--particles", "10000", "--beams", "30", "--seed", "3",
        "--start", "300", "--stop", "900", "--likelihood-scale", "0.02", "--alphas", "0.2,0.05,0.02,0.05",
        "--recovery", "0.001,0.1"])
    assert st["injected_particles"] > 0 and st["converged"] and st["success"]
    assert st["final_error_m"] < 1.0 and st["final_error_rad"] < 0.5

"""RBPF grid SLAM: copy-on-write tile maps against dense oracles, matcher, planted loop, reproducibility."""

import sys
from pathlib import Path

import numpy as np
import pytest

sys.path.insert(0, str(Path(__file__).parent))
from naive_slam import cast, loop_log, loop_world, scan_log  # noqa: E402

from dyngrid.geometry import ominus  # noqa: E402
from dyngrid.metrics.ate import ate  # noqa: E402
from dyngrid.slam.rbpf import (RBPFOptions, TileMaps, _hill_climb, _scan_cells,  # noqa: E402
                               rbpf_slam, scan_odometry)

ANG = np.radians(np.arange(-90.0, 90.0, 1.0))


def _dense_apply(grid, cells, delta, lmin, lmax):
    for c in cells:  # one at a time: the same cell can occur twice in a scan
        iy, ix = divmod(int(c), grid.shape[1])
        grid[iy, ix] = np.clip(grid[iy, ix] + delta, lmin, lmax)


def test_tile_maps_match_dense_oracle_through_resampling():
    rng = np.random.default_rng(0)
    ang = ANG[::4]
    opt = RBPFOptions(resolution=0.1, tile=8)
    W = H = 200
    maps = TileMaps(4, (-10.0, -10.0), W, H, opt.resolution, opt.tile)
    dense = [np.zeros((H, W), np.float32) for _ in range(4)]
    buf = np.empty(ANG.size * 400, dtype=np.int64)
    for step in range(12):
        for p in range(4):
            pose = np.array([rng.uniform(-3, 3), rng.uniform(-3, 3), rng.uniform(-3, 3)])
            r = rng.uniform(0.5, 8.0, ang.size)
            r[rng.random(ang.size) < 0.1] = 30.0  # no-return beams
            maps.integrate(p, pose, ang, r, 30.0, opt, buf)
            nm, hits = _scan_cells(pose, ang, r, 30.0, -10.0, -10.0, 1 / opt.resolution, W, H, buf)
            _dense_apply(dense[p], buf[:nm].copy(), opt.l_free, opt.l_min, opt.l_max)
            _dense_apply(dense[p], hits, opt.l_occ, opt.l_min, opt.l_max)
        if step % 3 == 2:
            idx = rng.integers(0, 4, 4)
            maps.resample(idx)
            dense = [dense[i].copy() for i in idx]
        for p in range(4):
            np.testing.assert_allclose(maps.full(p), dense[p], atol=1e-5)
    # reference counts are consistent: every tile referenced exactly refcount times
    used = maps.directory[maps.directory >= 0]
    counts = np.bincount(used, minlength=maps.refcount.size)
    np.testing.assert_array_equal(counts, maps.refcount)
    # sharing saves memory: fewer tiles than one private copy per particle
    assert maps.tiles_in_use() <= used.size


def test_hill_climb_recovers_planted_offset():
    opt = RBPFOptions(resolution=0.05, tile=16)
    maps = TileMaps(1, (-10.0, -10.0), 400, 400, opt.resolution, opt.tile)
    buf = np.empty(ANG.size * 800, dtype=np.int64)
    log, truth = loop_log(seed=1, laps=1)
    angles = log.laser.angles
    # a map from exact poses of the first 40 scans (shifted into the grid)
    for k in range(0, 40, 2):
        pose = truth[k] - [10.0, 6.0, 0.0]
        maps.integrate(0, pose, angles, log.ranges[k], 30.0, opt, buf)
    from dyngrid.slam.scanmatch import scan_points
    rng = np.random.default_rng(2)
    errs = []
    for k in range(1, 40, 4):
        true = truth[k] - [10.0, 6.0, 0.0]
        start = true + [rng.uniform(-0.1, 0.1), rng.uniform(-0.1, 0.1), rng.uniform(-0.05, 0.05)]
        pts = scan_points(log.ranges[k], angles, 30.0)[::2]
        xs, best, _ = _hill_climb(maps.pool, maps.directory[0], maps.tile, maps.width, maps.height,
                                  maps.origin[0], maps.origin[1], opt.resolution, pts, start, opt.sigma,
                                  opt.occ_logodds, opt.kernel, 0.05, 0.05, 6)
        errs.append(np.hypot(*(xs[:2] - true[:2])))
    assert np.median(errs) < 0.03


@pytest.fixture(scope="module")
def sim():
    return loop_log(seed=0)


def test_rbpf_planted_loop_and_reproducible(sim):
    log, truth = sim
    opt = RBPFOptions(particles=4)
    res = rbpf_slam(log, opt, seed=3)
    a = ate(log.timestamps, res.poses, log.timestamps, truth)
    a_odom = ate(log.timestamps, log.odom, log.timestamps, truth)
    assert a_odom.rmse > 0.5
    assert a.rmse < 0.1, a.rmse
    assert res.stats["updates"] == len(res.update_scans) - 1
    gm = res.gridmap()
    assert gm.occupied_mask().sum() > 500
    again = rbpf_slam(log.subset(slice(0, 120)), opt, seed=3)
    again2 = rbpf_slam(log.subset(slice(0, 120)), opt, seed=3)
    np.testing.assert_array_equal(again.poses, again2.poses)
    other = rbpf_slam(log.subset(slice(0, 120)), opt, seed=4)
    assert not np.array_equal(other.poses, again.poses)


def test_cli_slam_rbpf(tmp_path, sim):
    from dyngrid.cli.main import main
    from dyngrid.io.carmen import write_scanlog
    from dyngrid.io.tum import read_tum

    log, truth = sim
    logp = tmp_path / "sim.log"
    write_scanlog(logp, log.subset(slice(0, 60)))
    out = tmp_path / "r.tum"
    assert main(["slam", str(logp), "--method", "rbpf", "--particles", "3", "--out", str(out),
                 "--stats", str(tmp_path / "s.json")]) == 0
    t, p = read_tum(out)
    assert len(t) == 60 and np.all(np.isfinite(p))
    assert main(["slam", str(logp), "--method", "rbpf", "--particles", "0", "--out", str(out)]) == 1


def _reversing_log(seed=0):
    """The robot drives east along the bottom corridor of :func:`loop_world`, reverses 3 m, drives on; the
    wheel odometry counts the reversing as forward motion (as the fr079 log's does), with small noise."""

    rng = np.random.default_rng(seed)
    segs = loop_world(seed)
    x = np.concatenate([np.arange(2.0, 10.0, 0.1), np.arange(10.0, 7.0, -0.1), np.arange(7.0, 13.0, 0.1)])
    truth = np.column_stack([x, np.full_like(x, 2.0), np.zeros_like(x)])
    inc = ominus(truth[:-1], truth[1:])
    inc[:, 0] = np.abs(inc[:, 0])  # reversing reported as driving forward
    inc += rng.normal(0, (0.005, 0.002, 0.002), inc.shape)
    return scan_log(segs, truth, inc, rng), truth


def test_scan_odometry_recovers_odometry_that_counts_reversing_as_forward():
    """Between filter updates (0.5 m) the odometry is off by up to 1 m here, far beyond the hill climb's
    reach; scan by scan it is off by 0.2 m, inside the correlative window of the scan-matched odometry."""
    log, truth = _reversing_log()
    L, fails = scan_odometry(log, RBPFOptions())
    assert fails == 0
    err = ominus(L, truth)  # laser offset is zero
    # dead reckoning still: it drifts along the corridor (0.19 m at the end, 15 m driven), but heading holds
    assert np.max(np.hypot(err[:, 0], err[:, 1])) < 0.3
    assert np.max(np.abs(err[:, 2])) < 0.01
    step_err = ominus(L[:-1], L[1:]) - ominus(truth[:-1], truth[1:])
    assert np.max(np.abs(step_err[:, :2])) < 0.1  # the wheels are off by 0.2 m per reversing scan
    odo_err = np.hypot(*(log.odom[-1, :2] - truth[-1, :2]))
    assert odo_err > 5.0  # 3 m reversed counted forward: 6 m off
    # the filter: with the scan-matched increments it tracks, with the wheel increments it loses track
    a = ate(log.timestamps, rbpf_slam(log, RBPFOptions(particles=2), seed=0).poses, log.timestamps, truth)
    b = ate(log.timestamps, rbpf_slam(log, RBPFOptions(particles=2, scan_odometry=False), seed=0).poses,
            log.timestamps, truth)
    assert a.rmse < 0.05, a.rmse
    assert b.rmse > 0.5, b.rmse


@pytest.mark.slow
@pytest.mark.data
@pytest.mark.parametrize("name,limit", [("intel-lab/intel", 0.070), ("fr079/fr079", 0.061)])
def test_real_data_rbpf_at_least_gmapping(name, limit, shared_data):
    """Kümmerle et al. 2009 report GMapping at 0.070 m (Intel) and 0.061 m (fr079); 30 particles."""
    d = shared_data
    from dyngrid.io.carmen import read_scanlog
    from dyngrid.io.relations import read_relations
    from dyngrid.metrics.relations import relation_error

    log = read_scanlog(d / f"{name}.clf.bz2")
    res = rbpf_slam(log, RBPFOptions(particles=30), seed=0)
    err = relation_error(log.timestamps, res.poses, read_relations(d / f"{name}.relations"))
    assert err.trans_mean <= limit
    assert res.stats["t_total"] < float(log.timestamps[-1] - log.timestamps[0])


def test_a_jump_between_two_scans_is_a_relocation_not_motion():
    """Sessions joined with their true junction motion (``sessions concat --align truepos``) jump metres in
    one scan interval.  Planted: 4 m along the corridor between two scans, odometry jumping the same.  As a
    relocation every particle moves exactly; as motion, the odometry model's samples (noise growing with the
    distance: σ_rot ≈ 0.9 rad here) would be used wherever the match fails."""
    from dyngrid.io.scanlog import LaserConfig, ScanLog

    rng = np.random.default_rng(1)
    segs = loop_world(0)
    x = np.concatenate([np.arange(2.0, 5.0, 0.1), np.arange(9.0, 13.0, 0.1)])
    truth = np.column_stack([x, np.full_like(x, 2.0), np.zeros_like(x)])
    laser = LaserConfig(180, -np.pi / 2, np.pi / 180, 30.0)
    ranges = np.array([cast(segs, q, laser.angles, 30.0) for q in truth]) + rng.normal(0, 0.01, (len(x), 180))
    t = 100.0 + 0.1 * np.arange(len(x))
    log = ScanLog(timestamps=t, ranges=ranges, odom=truth.copy(), pose=truth.copy(), laser=laser,
                  stamp_strings=[f"{v:.6f}" for v in t])
    res = rbpf_slam(log, RBPFOptions(particles=8), seed=0)
    assert res.stats["relocations"] == 1
    a = ate(log.timestamps, res.poses, log.timestamps, truth, align=False)
    assert a.max < 0.1, a.max
    # as motion it is seen too (counted 0 times) — and here the hill climb from the mean still finds the
    # corridor; it is where the match fails (the sparse parking lot) that the scattered samples are kept
    r = rbpf_slam(log, RBPFOptions(particles=8, relocation=(1e9, 1e9)), seed=0)
    assert r.stats["relocations"] == 0

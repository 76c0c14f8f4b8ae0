"""The simulated day: determinism, read-back, maps agreeing with the laser, the day pattern, odometry."""

import filecmp
import json
import math

import numpy as np
import pytest

from dyngrid.geometry import ominus, oplus
from dyngrid.io.carmen import read_scanlog
from dyngrid.io.mapserver import load_map
from dyngrid.sim.day import endpoint_fraction, parking_world, populate, simulate_day, simulate_session
from dyngrid.sim.parking import ParkingProcess, simulate_occupancy
from dyngrid.sim.raster import world_map
from dyngrid.sim.robot import (DROPOUT, HIT_SEMI_STATIC, HIT_STATIC, NO_RETURN, SPURIOUS, corrupt_ranges,
                               follow_route, simulate_odometry)
from dyngrid.sim.world import LaserSpec, OdometrySpec


@pytest.fixture(scope="module")
def day(tmp_path_factory):
    """A reduced day: sessions at 8, 9 and 10 h, 40 s each, seed 7 (written twice for determinism)."""
    a = tmp_path_factory.mktemp("dayA")
    b = tmp_path_factory.mktemp("dayB")
    w = parking_world(sessions=3, start_hour=8, duration=40.0)
    ma = simulate_day(w, a, seed=7)
    simulate_day(parking_world(sessions=3, start_hour=8, duration=40.0), b, seed=7)
    return a, b, ma


def test_same_seed_gives_byte_identical_files(day):
    a, b, man = day
    names = sorted(p.name for p in a.iterdir())
    assert names == sorted(p.name for p in b.iterdir())
    assert len(names) == 2 + 4 * 3 + 1
    match, mismatch, errors = filecmp.cmpfiles(a, b, names, shallow=False)
    assert mismatch == [] and errors == []


def test_different_seed_gives_a_different_day(day, tmp_path):
    a, _, man = day
    m2 = simulate_day(parking_world(sessions=1, start_hour=8, duration=40.0), tmp_path, seed=8)
    assert (tmp_path / "s01_0800.log").read_bytes() != (a / "s01_0800.log").read_bytes()
    assert (tmp_path / "s01_0800.pgm").read_bytes() != (a / "s01_0800.pgm").read_bytes()
    assert m2["cars"] != man["cars"]


def test_reduced_day_is_a_prefix_of_a_longer_one(day, tmp_path):
    a, _, _ = day
    simulate_day(parking_world(sessions=1, start_hour=8, duration=40.0), tmp_path, seed=7)
    for ext in (".log", ".pgm", ".labels.npy"):
        assert (tmp_path / f"s01_0800{ext}").read_bytes() == (a / f"s01_0800{ext}").read_bytes()


def test_logs_read_back_and_endpoints_fall_on_occupied_cells(day):
    a, _, man = day
    for s in man["sessions"]:
        log = read_scanlog(a / s["log"])
        labels = np.load(a / s["labels"])
        gm = load_map(a / s["map"])
        assert len(log) == s["scans"] == labels.shape[0] and log.num_beams == 180
        assert log.laser.max_range == 30.0
        assert np.all(np.isfinite(log.true_pose))
        assert np.all(np.diff(log.timestamps) > 0)
        np.testing.assert_allclose(log.pose, log.odom)  # FLASER x y theta = odometry (laser offset 0)
        lp = log.laser_poses("true_pose")
        keep = (labels == HIT_STATIC) | (labels == HIT_SEMI_STATIC)
        frac = endpoint_fraction(log.ranges, lp, log.laser.angles, gm, keep)
        frac1 = endpoint_fraction(log.ranges, lp, log.laser.angles, gm, keep, slack_cells=1)
        # σ = 2 cm noise pushes a few end points just outside the object's boundary cell
        assert frac >= 0.93, (s["name"], frac)
        assert frac1 >= 0.999, (s["name"], frac1)
        assert frac == pytest.approx(s["endpoints_on_occupied"], abs=2e-3)  # 3-decimal ranges in the log
        # readings are max range exactly where nothing (or a dropout) was seen
        np.testing.assert_array_equal(log.ranges >= 30.0, (labels == NO_RETURN) | (labels == DROPOUT))


def test_exact_ranges_end_on_occupied_cells_of_the_session_map():
    w, _ = populate(parking_world(sessions=2, start_hour=10, duration=40.0), seed=3)
    for k, s in enumerate(w.sessions):
        res = simulate_session(w, k, 3)
        gm = world_map(w, s.start)
        from dyngrid.sim.world import STATIC, SEMI_STATIC

        cat = w.category_of_ids()
        keep = (res.hit_ids >= 0) & np.isin(cat[np.maximum(res.hit_ids, 0)], [STATIC, SEMI_STATIC])
        assert endpoint_fraction(res.exact, res.true_pose, w.laser.angles, gm, keep) == 1.0
        # and the static map misses the parked cars: semi-static end points are free there
        static = world_map(w, None)
        semi = res.labels == HIT_SEMI_STATIC
        if semi.any():
            assert endpoint_fraction(res.exact, res.true_pose, w.laser.angles, static, semi) < 0.05


def test_manifest_counts_and_occupancy(day):
    a, _, man = day
    m = json.loads((a / "manifest.json").read_text())
    assert m == man
    assert m["seed"] == 7 and len(m["spots"]["names"]) == 72 == len(m["spots"]["polygons"])
    occ = np.array(m["spots"]["occupancy"])
    assert occ.shape == (3, 72)
    for row, s in zip(occ, m["sessions"]):
        assert row.sum() == s["parked_cars"] == len(s["occupied_spots"])
        present = [c for c in m["cars"] if c["t0"] <= s["start_s"] < c["t1"]]
        assert sorted(c["spot"] for c in present) == s["occupied_spots"]
    np.testing.assert_allclose(m["spots"]["occupied_fraction"], occ.mean(axis=0), atol=1e-4)
    # one car per spot at a time
    for sp in range(72):
        iv = sorted((c["t0"], c["t1"]) for c in m["cars"] if c["spot"] == sp)
        assert all(b[0] >= a_[1] - 1e-6 for a_, b in zip(iv[:-1], iv[1:]))


def _counts(seed, hours):
    w = parking_world()
    cars = simulate_occupancy(w.parking["spots"], w.parking["entrance"], ParkingProcess(),
                              np.random.default_rng(seed))
    return np.array([[sum(c["t0"] <= h * 3600 < c["t1"] for c in cars) for h in hours]]), cars, w


def test_day_pattern_early_empty_midday_full_evening_emptying():
    hours = list(range(7, 19))
    counts = np.vstack([_counts(s, hours)[0] for s in range(20)])
    mean = counts.mean(axis=0)
    n = 72
    assert mean[0] < 0.15 * n and mean[1] < 0.3 * n  # 7:00, 8:00
    assert np.all(mean[4:9] > 0.8 * n)  # 11:00-15:00
    assert mean[-1] < 0.4 * n and mean[-1] < mean[-2] < mean[-3]  # emptying from 16:00
    assert np.argmax(np.diff(mean)) in (1, 2)  # biggest rise between 8 and 10
    assert np.all(counts[:, 0] < counts[:, 5])  # every seed: fuller at noon than at 7


def test_cars_fill_from_the_entrance_corner():
    closer = []
    for seed in range(20):
        _, cars, w = _counts(seed, [9])
        spots = w.parking["spots"]
        centre = 0.5 * (spots[:, :2] + spots[:, 2:])
        d = np.hypot(*(centre - w.parking["entrance"]).T)
        occ = np.zeros(len(spots), bool)
        for c in cars:
            if c["t0"] <= 9 * 3600 < c["t1"]:
                occ[c["spot"]] = True
        closer.append(d[occ].mean() < d[~occ].mean())
        near, far = d < np.median(d), d >= np.median(d)
        if seed == 0:
            assert occ[near].mean() > occ[far].mean() + 0.2
    assert np.mean(closer) >= 0.9


def test_parked_cars_keep_their_pose_and_fit_the_size_ranges():
    _, cars, w = _counts(1, [12])
    for c in cars:
        L, W = c["size"]
        assert 3.6 <= L <= 5.2 and 1.6 <= W <= 2.0
        assert c["t1"] > c["t0"]
        sp = w.parking["spots"][c["spot"]]
        assert sp[0] <= c["center"][0] <= sp[2] and sp[1] <= c["center"][1] <= sp[3]
        assert abs(math.sin(c["yaw"])) > math.cos(math.radians(4))  # along the spot (north-south)


def test_follow_route_hits_waypoints_at_speed():
    t, poses, tv, rv = follow_route([[0, 0], [4, 0], [4, 3]], speed=0.8, turn_rate=0.5, rate_hz=10)
    dur = 4 / 0.8 + (math.pi / 2) / 0.5 + 3 / 0.8
    assert t[-1] == pytest.approx(math.floor(dur * 10) / 10)
    np.testing.assert_allclose(poses[0], [0, 0, 0], atol=1e-12)
    np.testing.assert_allclose(poses[-1, :2], [4, 3], atol=0.08 + 1e-9)
    steps = np.hypot(*np.diff(poses[:, :2], axis=0).T)
    assert steps.max() <= 0.08 + 1e-9
    assert set(np.unique(tv)) <= {0.0, 0.8} and np.all(np.abs(rv) <= 0.5 + 1e-12)


def test_odometry_without_errors_is_the_true_motion_and_with_errors_drifts():
    _, poses, _, _ = follow_route([[0, 0], [10, 0], [10, 10], [0, 10]], 0.8, 0.8, 5)
    exact = simulate_odometry(poses, OdometrySpec(0, 0, 0, 0, 0, 0, 0), np.random.default_rng(0))
    aligned = oplus(poses[0], ominus(exact[0], exact))
    np.testing.assert_allclose(aligned[:, :2], poses[:, :2], atol=1e-9)
    noisy = simulate_odometry(poses, OdometrySpec(), np.random.default_rng(0))
    drift = oplus(poses[0], ominus(noisy[0], noisy[-1])) - poses[-1]
    assert 0.05 < np.hypot(drift[0], drift[1]) < 3.0
    # the relative motion between scans stays close to the truth (no jumps)
    rel_true = ominus(poses[:-1], poses[1:])
    rel_odo = ominus(noisy[:-1], noisy[1:])
    assert np.abs(rel_true - rel_odo)[:, :2].max() < 0.02


def test_corrupt_ranges_statistics():
    rng = np.random.default_rng(0)
    spec = LaserSpec(sigma=0.02, p_dropout=0.01, p_spurious=0.005)
    r = np.full((400, 180), 10.0)
    cat = np.zeros(r.shape, np.int8)
    out, lab = corrupt_ranges(r, cat, spec, rng)
    hit = lab == HIT_STATIC
    assert np.std(out[hit] - 10.0) == pytest.approx(0.02, rel=0.05)
    assert abs(np.mean(out[hit] - 10.0)) < 1e-3
    assert np.mean(lab == DROPOUT) == pytest.approx(0.01, rel=0.15)
    assert np.mean(lab == SPURIOUS) == pytest.approx(0.005 * 0.99, rel=0.2)
    assert np.all(out[lab == DROPOUT] == spec.max_range)
    assert np.all(out[lab == SPURIOUS] < 10.0)
    none, lab2 = corrupt_ranges(np.full((3, 5), 30.0), np.full((3, 5), -1, np.int8),
                                LaserSpec(p_spurious=0.0), rng)
    assert np.all(none == 30.0) and np.all(lab2 == NO_RETURN)

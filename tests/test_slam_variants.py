"""Log variants (beams resampled, laser-message odometry, corrupted odometry, cut at a loop) against oracles;
graph SLAM on them: planted truth in the fast suite, the real logs' relations in the slow one."""

import sys
from pathlib import Path

import numpy as np
import pytest

sys.path.insert(0, str(Path(__file__).parent))
from naive_slam import cast, loop_log, loop_world  # noqa: E402

from dyngrid.geometry import ominus  # noqa: E402
from dyngrid.io.relations import Relations, seconds_to_us  # noqa: E402
from dyngrid.io.scanlog import LaserConfig, ScanLog  # noqa: E402
from dyngrid.slam.variants import (VARIANTS, corrupt_odometry, cut_at_loop, fan_360, make_variant,  # noqa: E402
                                   resample_beams, thin_scans, write_variant)


def _relations(t, poses, pairs):
    t1 = [f"{t[a]:.6f}" for a, _ in pairs]
    t2 = [f"{t[b]:.6f}" for _, b in pairs]
    a = np.array([p[0] for p in pairs])
    b = np.array([p[1] for p in pairs])
    return Relations(t1=t1, t2=t2, t1_us=seconds_to_us(t[a]), t2_us=seconds_to_us(t[b]),
                     delta=ominus(poses[a], poses[b]))


def test_resample_beams_against_exact_ranges():
    """Ranges resampled from 180 to 361 beams against the ranges cast exactly along the new bearings."""
    segs = loop_world(0)
    poses = np.array([[2.0, 2.0, 0.3], [10.0, 10.0, 3.0], [18.0, 6.0, 1.6]])
    laser = LaserConfig(180, -np.pi / 2, np.pi / 180, 30.0)
    ranges = np.array([cast(segs, p, laser.angles, 30.0) for p in poses])
    log = ScanLog(timestamps=np.arange(3.0), ranges=ranges, odom=poses, pose=poses, laser=laser)
    out = resample_beams(log, 361)
    assert out.laser.num_beams == 361 and out.ranges.shape == (3, 361)
    np.testing.assert_allclose(out.laser.angles[[0, -1]], [-np.pi / 2, np.pi / 2])
    exact = np.array([cast(segs, p, out.laser.angles, 30.0) for p in poses])
    err = np.abs(out.ranges - exact)
    # interpolated or nearest: within a beam step's worth of range change; most beams within 2 cm
    assert np.median(err) < 0.02
    assert np.mean(err < 0.1) > 0.9
    # beams on the source bearings are the source readings
    np.testing.assert_allclose(out.ranges[:, 0:360:2], ranges[:, :180], atol=1e-12)


def test_resample_keeps_no_return_and_blanks_outside_the_fan():
    laser = LaserConfig(4, -0.3, 0.2, 10.0)  # bearings -0.3 .. 0.3
    r = np.array([[2.0, 10.0, 3.0, 3.05]])
    log = ScanLog(timestamps=np.zeros(1), ranges=r, odom=np.zeros((1, 3)), pose=np.zeros((1, 3)), laser=laser)
    out = resample_beams(log, 361).ranges[0]
    a = resample_beams(log, 361).laser.angles
    inside = np.abs(a) <= 0.3 + 1e-9
    far = (a < -0.5 - 1e-9) | (a > 0.5 + 1e-9)
    assert np.all(out[far] == 10.0)
    # between beam 0 (2 m) and the no-return beam 1: nearest neighbour, never a blend
    between = (a > -0.3) & (a < -0.1)
    assert set(np.unique(out[between])) <= {2.0, 10.0}
    # beams 2 and 3 agree within 0.2 m: linear blend
    mid = np.argmin(np.abs(a - 0.2))
    w = (a[mid] - 0.1) / 0.2
    assert out[mid] == pytest.approx((1 - w) * 3.0 + w * 3.05)
    assert np.all((out[inside] >= 2.0) & (out[inside] <= 10.0))


def test_corrupt_odometry_touches_only_its_stretches():
    log, truth = loop_log(seed=0)
    out = corrupt_odometry(log, seed=3, stretches=4, stretch_s=1.0, heading_sigma=0.03, jumps=2, jump=0.4)
    u0 = ominus(log.odom[:-1], log.odom[1:])
    u1 = ominus(out.odom[:-1], out.odom[1:])
    same = np.all(np.abs(u1 - u0) < 1e-9, axis=1)
    rev = (np.abs(u1[:, 0] + u0[:, 0]) < 1e-9) & (np.abs(u1[:, 1] + u0[:, 1]) < 1e-9) & ~same
    jumped = ~same & ~rev
    assert rev.sum() == 4 * 10  # four stretches of 1 s at 10 Hz
    assert jumped.sum() == 2
    np.testing.assert_allclose(np.hypot(*(u1[jumped, :2] - u0[jumped, :2]).T), 0.4, atol=1e-9)
    np.testing.assert_array_equal(out.ranges, log.ranges)
    again = corrupt_odometry(log, seed=3, stretches=4, stretch_s=1.0, heading_sigma=0.03, jumps=2, jump=0.4)
    np.testing.assert_array_equal(again.odom, out.odom)
    other = corrupt_odometry(log, seed=4, stretches=4, stretch_s=1.0, heading_sigma=0.03, jumps=2, jump=0.4)
    assert np.abs(other.odom - out.odom).max() > 0.1


def test_cut_at_loop_ends_where_the_first_long_relation_closes():
    log, truth = loop_log(seed=0)
    t = log.timestamps
    pairs = [(k, k + 5) for k in range(0, len(t) - 5, 20)] + [(10, 300), (5, 350)]
    rel = _relations(t, truth, pairs)
    cut, rel2 = cut_at_loop(log, rel, loop_gap=20.0)
    assert len(cut) == 301  # the log ends at scan 300, where (10, 300) closes the loop (29 s)
    assert len(rel2) == sum(1 for a, b in pairs if b <= 300)
    assert np.all(seconds_to_us(cut.timestamps)[-1] >= rel2.t2_us)


def test_write_variant_reads_back(tmp_path):
    from dyngrid.io.carmen import read_scanlog
    from dyngrid.io.relations import read_relations

    log, truth = loop_log(seed=0)
    log = log.subset(slice(0, 60))
    rel = _relations(log.timestamps, truth, [(k, k + 5) for k in range(0, 50, 7)])
    for name in VARIANTS[:3]:
        lp, rp = write_variant(name, log, rel, tmp_path, "sim")
        back = read_scanlog(lp)
        v, _ = make_variant(name, log, rel)
        assert len(back) == len(v) and back.num_beams == v.num_beams
        np.testing.assert_allclose(back.ranges, v.ranges, atol=6e-4)
        np.testing.assert_allclose(back.odom[:, :2], v.odom[:, :2], atol=2e-6)
        assert len(read_relations(rp)) == len(rel)
    kinds = {ln.split()[0] for ln in (tmp_path / "sim-laserodom.log").read_text().splitlines()
             if not ln.startswith("#")}
    assert kinds <= {"PARAM", "ROBOTLASER1"} and "ROBOTLASER1" in kinds
    with pytest.raises(ValueError):
        make_variant("nope", log, rel)


def test_thin_scans_keeps_the_relations_and_about_the_target():
    log, truth = loop_log(seed=0)
    n = len(log)
    pairs = [(k, k + 5) for k in range(3, n - 5, 37)]
    rel = _relations(log.timestamps, truth, pairs)
    idx = thin_scans(log, rel, target=n // 4)
    named = {a for a, _ in pairs} | {b for _, b in pairs}
    assert named <= set(idx.tolist())
    assert abs(len(idx) - n // 4) <= len(named) + 2 and np.all(np.diff(idx) > 0)
    v, r = make_variant("sparse", log, rel)  # fewer scans than the variant's 2,000: all kept
    assert len(r) == len(rel) and v.num_beams == 361 and len(v) == n


def test_fan_360_against_exact_ranges():
    """Bearings in front take the nearest source beam (exact within half a source step), the rear none."""
    segs = loop_world(0)
    pose = np.array([6.0, 5.0, 0.4])
    ang = np.radians(np.arange(-90.0, 90.0, 0.5))  # a 360-beam source, 0.5° apart
    src = ScanLog(timestamps=np.array([1.0]), ranges=cast(segs, pose, ang, 30.0)[None, :],
                  odom=pose[None, :], pose=pose[None, :], laser=LaserConfig(360, ang[0], np.radians(0.5), 30.0),
                  stamp_strings=["1.000000"])
    v = fan_360(src, 361)
    dst = v.laser.angles
    assert v.num_beams == 361 and abs(dst[0] + np.pi) < 1e-12 and abs(dst[-1] - np.pi) < 1e-12
    front = (dst >= ang[0] - 1e-9) & (dst <= ang[-1] + 1e-9)
    assert front.sum() == 180  # -90° .. 89° in 1° steps
    np.testing.assert_allclose(v.ranges[0, front], cast(segs, pose, dst[front], 30.0), rtol=0, atol=1e-12)
    assert np.all(v.ranges[0, ~front] == 30.0)


# ------------------------------------------------------------------------------------- real logs (slow)
LOGS = {"intel": "intel-lab/intel", "fr079": "fr079/fr079"}


def _real_variant(shared_data, stem, name, tmp_path):
    from dyngrid.io.carmen import read_scanlog
    from dyngrid.io.relations import read_relations

    base = shared_data / LOGS[stem]
    log = read_scanlog(f"{base}.clf.bz2")
    rel = read_relations(f"{base}.relations")
    if name == "original":
        return log, rel
    # through the file, as dyngrid slam reads it (ROBOTLASER1 without ODOM records for laserodom), with the
    # fan dyngrid slam takes (fan360: the data's 360°)
    from dyngrid.slam.fan import resolve_fan, states_angles

    lp, rp = write_variant(name, log, rel, tmp_path, stem)
    v, fan = resolve_fan(read_scanlog(lp), stated=states_angles(lp))
    assert fan["fov_deg"] == (360.0 if name == "fan360" else 180.0) or name == "original"
    return v, read_relations(rp)


@pytest.mark.slow
@pytest.mark.data
@pytest.mark.parametrize("name", ("original",) + VARIANTS)
@pytest.mark.parametrize("stem", sorted(LOGS))
def test_graph_slam_holds_on_the_variant(stem, name, shared_data, tmp_path):
    """Relations error ≤ 0.05 m and no relation more than 0.5 m off, on each variant of Intel and fr079;
    on the originals the mean within 0.5 mm of the measured 0.0170 m (Intel) and 0.0314 m (fr079)."""
    from dyngrid.metrics.relations import relation_errors
    from dyngrid.slam.graph import graph_slam

    log, rel = _real_variant(shared_data, stem, name, tmp_path)
    res = graph_slam(log)
    err, ok = relation_errors(log.timestamps, res.poses, rel)
    assert ok.all()
    tr = np.hypot(err[:, 0], err[:, 1])
    limit = {"intel": 0.0175, "fr079": 0.0319}[stem] if name == "original" else 0.05
    assert tr.mean() <= limit, (tr.mean(), limit)
    assert tr.max() <= 0.5, (tr.max(), int((tr > 0.5).sum()))

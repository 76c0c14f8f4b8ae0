"""CARMEN, map_server and TUM readers/writers: round trips, map_server semantics, clear errors."""

from __future__ import annotations

import bz2
import gzip
import math

import numpy as np
import pytest
from hypothesis import given, settings, strategies as st

from dyngrid.errors import InputError
from dyngrid.geometry import oplus
from dyngrid.grid.gridmap import GridMap
from dyngrid.io.carmen import iter_records, read_scanlog, write_scanlog
from dyngrid.io.mapserver import load_map, save_map
from dyngrid.io.scanlog import LaserConfig, ScanLog
from dyngrid.io.tum import read_tum, write_tum


def _flaser(n=4, ranges=None, pose="1 2 0.5", odom="1 2 0.5", t="10.5"):
    r = ranges if ranges is not None else " ".join(["1.5"] * n)
    return f"FLASER {n} {r} {pose} {odom} {t} host 0.5\n"


def _write(tmp_path, text, name="a.log"):
    p = tmp_path / name
    p.write_text(text)
    return p


# ------------------------------------------------------------------------------------------- CARMEN
def test_reads_all_record_types(tmp_path):
    text = ("# a comment\n"
            "PARAM robot_frontlaser_offset 0.25 host 0\n"
            "ODOM 0 0 0 0.1 0.2 0 10.0 host 0.0\n"
            "TRUEPOS 5 6 0.1 0 0 0 10.0 host 0.0\n"
            "TRUEPOS 7 6 0.3 0 0 0 11.0 host 1.0\n"
            + _flaser(4, pose="1.25 2 0", odom="1 2 0", t="10.5")
            + "SYNC tag 10.6 host 0.6\n"
            "ROBOTLASER1 0 -1.5708 3.1416 1.0472 30 0.01 0 4 1 2 3 4 0 "
            "0.1 0 0 0 0 0 0 0 0 0 0 12.0 host 2.0\n")
    p = _write(tmp_path, text)
    recs = list(iter_records(p))
    kinds = [type(r).__name__ for r in recs]
    assert kinds == ["Comment", "Param", "Odom", "TruePos", "TruePos", "Laser", "Laser"]
    log = read_scanlog(p)  # first laser type: FLASER
    assert len(log) == 1 and log.laser.offset == (0.25, 0.0, 0.0)
    # x y theta was the laser pose: the robot pose is 0.25 m behind it
    np.testing.assert_allclose(log.pose[0], [1.0, 2.0, 0.0], atol=1e-12)
    # TRUEPOS interpolated half-way between t=10 and t=11
    np.testing.assert_allclose(log.true_pose[0], [6.0, 6.0, 0.2], atol=1e-12)
    assert log.stamp_strings == ["10.5"]
    rl = read_scanlog(p, laser="ROBOTLASER1")
    assert rl.num_beams == 4 and rl.laser.max_range == 30.0
    assert rl.laser.angle_increment == pytest.approx(1.0472)
    assert rl.laser.offset[0] == pytest.approx(0.1)


def test_flaser_beam_geometry():
    from dyngrid.io.carmen import flaser_angles
    assert flaser_angles(180) == (-math.pi / 2, math.pi / 180)
    assert flaser_angles(181)[1] == pytest.approx(math.pi / 180)
    assert flaser_angles(360)[1] == pytest.approx(math.pi / 360)


@pytest.mark.parametrize("line,field", [
    ("FLASER 4 1 2 3\n", "FLASER"),                                  # truncated
    (_flaser(4, ranges="1 2 x 4"), "FLASER range[2]"),                # not a number
    (_flaser(4, ranges="1 2 nan 4"), "FLASER range[2]"),
    (_flaser(4, ranges="1 -2 3 4"), "FLASER range[1]"),
    (_flaser(4, ranges="1 2 inf 4"), "FLASER range[2]"),
    ("ODOM 0 0 zero 0 0 0 1 h 1\n", "ODOM odom_theta"),
    ("FLASER four 1 2\n", "FLASER num_readings"),
])
def test_bad_lines_name_file_line_field(tmp_path, line, field):
    p = _write(tmp_path, "# header\n" + _flaser(4) + line)
    with pytest.raises(InputError) as ei:
        read_scanlog(p)
    err = ei.value
    assert err.path == str(p) and err.line == 3 and err.field == field
    assert str(err).startswith(f"{p}:3: {field}: ")


def test_lenient_counts_skips(tmp_path):
    p = _write(tmp_path, _flaser(4) + "FLASER 4 1 2\n" + _flaser(4, t="11") + _flaser(5, t="12"))
    log = read_scanlog(p, lenient=True)
    assert len(log) == 2 and log.skipped == 2


def test_beam_count_change_is_an_error(tmp_path):
    p = _write(tmp_path, _flaser(4) + _flaser(5, t="11"))
    with pytest.raises(InputError, match="beam count changes") as ei:
        read_scanlog(p)
    assert ei.value.line == 2


@pytest.mark.parametrize("suffix,opener", [(".gz", gzip.open), (".bz2", bz2.open)])
def test_compressed_and_truncated(tmp_path, suffix, opener):
    text = "".join(_flaser(4, t=f"{10 + i}") for i in range(200))
    p = tmp_path / f"a.log{suffix}"
    with opener(p, "wt") as fh:
        fh.write(text)
    assert len(read_scanlog(p)) == 200
    data = p.read_bytes()
    cut = tmp_path / f"cut.log{suffix}"
    cut.write_bytes(data[: len(data) // 2])
    with pytest.raises(InputError) as ei:
        read_scanlog(cut)
    assert str(cut) in str(ei.value)


def _synthetic_log(n=30, beams=180, offset=0.2, seed=0):
    rng = np.random.default_rng(seed)
    amin, inc = -math.pi / 2, math.pi / beams
    odom = np.cumsum(rng.normal(0, 0.1, (n, 3)), axis=0)
    true = odom + rng.normal(0, 0.05, (n, 3))
    return ScanLog(timestamps=1000.0 + 0.2 * np.arange(n), ranges=np.round(rng.uniform(0.1, 30, (n, beams)), 3),
                   odom=np.round(odom, 6), pose=np.round(odom, 6),
                   laser=LaserConfig(beams, amin, inc, 30.0, (offset, 0.0, 0.0)),
                   logger_timestamps=0.2 * np.arange(n), true_pose=np.round(true, 6))


@pytest.mark.parametrize("name", ["r.log", "r.log.gz", "r.log.bz2"])
def test_scanlog_round_trip(tmp_path, name):
    log = _synthetic_log()
    p = tmp_path / name
    write_scanlog(p, log)
    back = read_scanlog(p)
    assert len(back) == len(log) and back.laser.offset == log.laser.offset
    assert back.laser.max_range == 30.0
    np.testing.assert_allclose(back.ranges, log.ranges, atol=5e-4)
    np.testing.assert_allclose(back.odom, log.odom, atol=1e-6)
    np.testing.assert_allclose(back.pose, log.pose, atol=2e-6)  # laser pose written, offset removed on read
    np.testing.assert_allclose(back.true_pose, log.true_pose, atol=1e-6)
    np.testing.assert_allclose(back.timestamps, log.timestamps, atol=1e-6)


def test_writer_is_deterministic(tmp_path):
    log = _synthetic_log(seed=3)
    for name in ["a.log.gz", "b.log.gz"]:
        write_scanlog(tmp_path / name, log)
    assert (tmp_path / "a.log.gz").read_bytes() == (tmp_path / "b.log.gz").read_bytes()


def test_laser_poses_apply_offset():
    log = _synthetic_log(n=3, offset=0.5)
    lp = log.laser_poses("true_pose")
    np.testing.assert_allclose(lp, oplus(log.true_pose, np.array([[0.5, 0, 0]])))


@pytest.mark.data
def test_real_logs(shared_data):
    raw = read_scanlog(shared_data / "intel-lab" / "intel.clf.bz2")
    assert len(raw) == 13631 and raw.num_beams == 180 and raw.laser.max_range == pytest.approx(81.83)
    fr = read_scanlog(shared_data / "fr079" / "fr079.clf.bz2")
    assert len(fr) == 4934 and fr.num_beams == 360 and fr.laser.offset[0] == pytest.approx(-0.04)
    # fr079 writes the laser pose: after removing the offset it coincides with the odometry
    np.testing.assert_allclose(fr.pose[:, :2], fr.odom[:, :2], atol=1e-5)


# ------------------------------------------------------------------------------------------ map_server
def _grid(seed=0, h=7, w=9):
    rng = np.random.default_rng(seed)
    prob = rng.choice([0.0, 1.0, np.nan], size=(h, w), p=[0.6, 0.3, 0.1]).astype(np.float32)
    return GridMap(prob, 0.05, (-1.5, 2.25, 0.0))


def test_map_round_trip_trinary(tmp_path):
    g = _grid()
    save_map(g, tmp_path / "m.yaml")
    back = load_map(tmp_path / "m.yaml")
    assert back.same_grid(g)
    np.testing.assert_array_equal(np.isnan(back.prob), np.isnan(g.prob))
    np.testing.assert_array_equal(back.prob[np.isfinite(g.prob)], g.prob[np.isfinite(g.prob)])


def test_map_row_order_and_origin(tmp_path):
    # one occupied cell at the bottom-left in memory must be the bottom-left pixel of the image
    prob = np.zeros((4, 5), np.float32)
    prob[0, 0] = 1.0
    save_map(GridMap(prob, 0.1, (0, 0, 0)), tmp_path / "m.yaml")
    from PIL import Image
    img = np.asarray(Image.open(tmp_path / "m.pgm"))
    assert img[-1, 0] == 0 and img[0, 0] == 254
    g = load_map(tmp_path / "m.yaml")
    ix, iy = g.world_to_cell(np.array([0.05, 0.05]))
    assert g.prob[iy, ix] == 1.0


def test_map_server_semantics(tmp_path):
    from PIL import Image
    px = np.array([[0, 100, 160, 205, 230, 254]], np.uint8)
    Image.fromarray(px).save(tmp_path / "m.pgm")
    base = "image: m.pgm\nresolution: 0.1\norigin: [0, 0, 0]\noccupied_thresh: 0.65\nfree_thresh: 0.196\n"
    (tmp_path / "t.yaml").write_text(base + "negate: 0\nmode: trinary\n")
    occ = (255 - px[0]) / 255.0  # 1.0 .61 .37 .196 .098 .004
    t = load_map(tmp_path / "t.yaml").prob[0]
    np.testing.assert_array_equal(np.isnan(t), [False, True, True, True, False, False])
    assert t[0] == 1.0 and t[4] == 0.0 and t[5] == 0.0
    (tmp_path / "s.yaml").write_text(base + "negate: 0\nmode: scale\n")
    s = load_map(tmp_path / "s.yaml").prob[0]
    expect_mid = np.floor(99 * (occ[1:4] - 0.196) / (0.65 - 0.196)) / 100
    np.testing.assert_allclose(s[1:4], expect_mid, atol=1e-6)
    (tmp_path / "n.yaml").write_text(base + "negate: 1\nmode: trinary\n")
    n = load_map(tmp_path / "n.yaml").prob[0]
    assert n[0] == 0.0 and n[5] == 1.0
    Image.fromarray(np.array([[0, 50, 100, 255]], np.uint8)).save(tmp_path / "r.pgm")
    (tmp_path / "r.yaml").write_text(base.replace("m.pgm", "r.pgm") + "mode: raw\n")
    r = load_map(tmp_path / "r.yaml").prob[0]
    np.testing.assert_allclose(r[:3], [0.0, 0.5, 1.0], atol=1e-6)
    assert np.isnan(r[3])


@pytest.mark.parametrize("yaml_text,field", [
    ("image: m.pgm\norigin: [0, 0, 0]\n", "resolution"),
    ("image: m.pgm\nresolution: -1\norigin: [0, 0, 0]\n", "resolution"),
    ("image: m.pgm\nresolution: 0.1\norigin: [0, 0]\n", "origin"),
    ("image: missing.pgm\nresolution: 0.1\norigin: [0, 0, 0]\n", "image"),
    ("image: m.pgm\nresolution: 0.1\norigin: [0, 0, 0]\nmode: fancy\n", "mode"),
    ("image: m.pgm\nresolution: 0.1\norigin: [0, 0, 0]\nresolutoin: 0.1\n", "resolutoin"),
    ("image: cut.pgm\nresolution: 0.1\norigin: [0, 0, 0]\n", "image"),
])
def test_bad_map_yaml(tmp_path, yaml_text, field):
    save_map(_grid(), tmp_path / "m.yaml")
    data = (tmp_path / "m.pgm").read_bytes()
    (tmp_path / "cut.pgm").write_bytes(data[: len(data) - 20])  # header says 9x7, data is short
    (tmp_path / "bad.yaml").write_text(yaml_text)
    with pytest.raises(InputError) as ei:
        load_map(tmp_path / "bad.yaml")
    assert ei.value.field == field and str(tmp_path / "bad.yaml") in str(ei.value)


def test_gridmap_transforms():
    g = GridMap(np.zeros((10, 20), np.float32), 0.5, (-2.0, 1.0, 0.0))
    ix, iy = g.world_to_cell(np.array([[-2.0, 1.0], [-1.76, 1.24], [7.99, 5.99], [-2.01, 1.0]]))
    assert list(ix) == [0, 0, 19, -1] and list(iy) == [0, 0, 9, 0]
    np.testing.assert_allclose(g.cell_to_world(3, 4), [-2.0 + 1.75, 1.0 + 2.25])
    assert list(g.in_bounds(ix, iy)) == [True, True, True, False]


# ------------------------------------------------------------------------------------------------ TUM
@settings(max_examples=30, deadline=None)
@given(st.lists(st.tuples(st.floats(-100, 100), st.floats(-100, 100), st.floats(-3.14159, 3.14159)),
                min_size=1, max_size=20))
def test_tum_round_trip(tmp_path_factory, poses):
    p = tmp_path_factory.mktemp("tum") / "t.tum"
    P = np.array(poses)
    t = 1e9 + np.arange(len(P)) * 0.1
    write_tum(p, t, P, header="dyngrid test")
    t2, P2 = read_tum(p)
    np.testing.assert_allclose(t2, t, atol=1e-6)
    np.testing.assert_allclose(P2[:, :2], P[:, :2], atol=1e-6)
    d = np.angle(np.exp(1j * (P2[:, 2] - P[:, 2])))
    assert np.all(np.abs(d) < 1e-7)


def test_tum_errors(tmp_path):
    p = tmp_path / "t.tum"
    p.write_text("1 0 0 0 0 0 0 1\n2 0 0 0 0 0 x 1\n")
    with pytest.raises(InputError) as ei:
        read_tum(p)
    assert ei.value.line == 2 and ei.value.field == "qz"
    p.write_text("1 0 0 0 0 0 0 3\n")
    with pytest.raises(InputError, match="quaternion"):
        read_tum(p)

"""ROS bags: reading LaserScan + odometry + tf into a ScanLog, writing bags, ``dyngrid convert`` and bag input
to ``localize``.  Bags are written with the rosbags package; the planted values (poses on a line at constant
speed, a tf chain composed by hand, REP 117 readings) are the oracles."""

from __future__ import annotations

import dataclasses
import json
import math

import numpy as np
import pytest
from hypothesis import given, settings, strategies as st
from rosbags.typesys import Stores, get_typestore, get_types_from_msg

from dyngrid.cli.main import main
from dyngrid.errors import InputError
from dyngrid.geometry import wrap_angle
from dyngrid.io.carmen import read_scanlog
from dyngrid.io.logs import read_log
from dyngrid.io.rosbag import BagTopics, read_rosbag, write_rosbag
from dyngrid.io.scanlog import LaserConfig, ScanLog
from dyngrid.io.mapserver import save_map

import naive_pf


# ------------------------------------------------------------------ a hand-made bag writer for planted data
class Bag:
    """Messages written by hand (ROS 1 or ROS 2), independent of :func:`write_rosbag`."""

    def __init__(self, path, version=1, mcap=False):
        self.ros1 = version == 1
        self.ts = get_typestore(Stores.ROS1_NOETIC if self.ros1 else Stores.ROS2_HUMBLE)
        if "tf2_msgs/msg/TFMessage" not in self.ts.types:
            self.ts.register(get_types_from_msg("geometry_msgs/TransformStamped[] transforms",
                                                "tf2_msgs/msg/TFMessage"))
        self.T = self.ts.types
        if self.ros1:
            from rosbags.rosbag1 import Writer

            self.w = Writer(path)
        else:
            from rosbags.rosbag2 import StoragePlugin, Writer

            self.w = Writer(path, version=9, storage_plugin=StoragePlugin.MCAP if mcap else StoragePlugin.SQLITE3)
        self.w.open()
        self.conns = {}

    def header(self, t, frame):
        sec = int(math.floor(t))
        st = self.T["builtin_interfaces/msg/Time"](sec=sec, nanosec=int(round((t - sec) * 1e9)))
        if self.ros1:
            return self.T["std_msgs/msg/Header"](seq=0, stamp=st, frame_id=frame)
        return self.T["std_msgs/msg/Header"](stamp=st, frame_id=frame)

    def q(self, yaw):
        return self.T["geometry_msgs/msg/Quaternion"](x=0.0, y=0.0, z=math.sin(yaw / 2), w=math.cos(yaw / 2))

    def put(self, topic, msg, t):
        if topic not in self.conns:
            self.conns[topic] = self.w.add_connection(topic, msg.__msgtype__, typestore=self.ts)
        data = (self.ts.serialize_ros1(msg, msg.__msgtype__) if self.ros1
                else self.ts.serialize_cdr(msg, msg.__msgtype__))
        self.w.write(self.conns[topic], int(round(t * 1e9)), data)

    def scan(self, topic, t, ranges, frame="laser", angle_min=-2.0, inc=0.01, rmin=0.05, rmax=20.0):
        r = np.asarray(ranges, np.float32)
        self.put(topic, self.T["sensor_msgs/msg/LaserScan"](
            header=self.header(t, frame), angle_min=angle_min, angle_max=angle_min + inc * (r.size - 1),
            angle_increment=inc, time_increment=0.0, scan_time=0.0, range_min=rmin, range_max=rmax, ranges=r,
            intensities=np.zeros(0, np.float32)), t)

    def odom(self, topic, t, x, y, yaw, child="base_link"):
        T = self.T
        z = np.zeros(36)
        pose = T["geometry_msgs/msg/Pose"](position=T["geometry_msgs/msg/Point"](x=x, y=y, z=0.0),
                                           orientation=self.q(yaw))
        v = T["geometry_msgs/msg/Vector3"](x=0.0, y=0.0, z=0.0)
        self.put(topic, T["nav_msgs/msg/Odometry"](
            header=self.header(t, "odom"), child_frame_id=child,
            pose=T["geometry_msgs/msg/PoseWithCovariance"](pose=pose, covariance=z),
            twist=T["geometry_msgs/msg/TwistWithCovariance"](twist=T["geometry_msgs/msg/Twist"](linear=v, angular=v),
                                                            covariance=z)), t)

    def tf(self, topic, t, links):
        T = self.T
        tfs = [T["geometry_msgs/msg/TransformStamped"](
            header=self.header(t, parent), child_frame_id=child,
            transform=T["geometry_msgs/msg/Transform"](
                translation=T["geometry_msgs/msg/Vector3"](x=x, y=y, z=0.3), rotation=self.q(yaw)))
            for parent, child, x, y, yaw in links]
        self.put(topic, T["tf2_msgs/msg/TFMessage"](transforms=tfs), t)

    def close(self):
        self.w.close()


def motion(t):
    """The planted robot path: constant speed on a line, constant turn rate (linear in t, so SE(2)-linear
    interpolation between odometry messages is exact)."""
    return np.stack([0.5 * t - 1.0, -0.2 * t + 3.0, wrap_angle(0.3 * t - 1.0)], axis=-1)


@pytest.fixture(params=["ros1", "ros2-sqlite3", "ros2-mcap"])
def planted(request, tmp_path):
    """Odometry at 50 Hz from t = 100.0, scans at 10 Hz from 99.853 (the first two before any odometry), a
    tf chain base_link → mount → laser, and REP 117 readings in scan 5."""
    v = 1 if request.param == "ros1" else 2
    path = tmp_path / ("run.bag" if v == 1 else "run")
    b = Bag(path, v, mcap=request.param.endswith("mcap"))
    b.tf("/tf_static", 100.0, [("base_link", "mount", 0.3, 0.0, math.pi / 2), ("mount", "laser", 0.1, 0.0, 0.0)])
    t_odom = 100.0 + 0.02 * np.arange(300)
    t_scan = 99.853 + 0.1 * np.arange(55)
    rng = np.random.default_rng(0)
    ranges = rng.uniform(0.5, 15.0, size=(t_scan.size, 401))
    ranges[5, :6] = [np.inf, np.nan, -np.inf, 0.01, 20.0, 25.0]
    events = sorted([(t, "o", i) for i, t in enumerate(t_odom)] + [(t, "s", i) for i, t in enumerate(t_scan)])
    for t, kind, i in events:
        if kind == "o":
            x, y, th = motion(t)
            b.odom("/odom", t, x, y, th)
        else:
            b.scan("/scan", t, ranges[i])
    b.close()
    return path, t_scan, ranges


def test_planted_bag_reads_scans_odometry_offset_and_rep117(planted):
    path, t_scan, ranges = planted
    log = read_rosbag(path)
    keep = (t_scan >= 100.0) & (t_scan <= 100.0 + 0.02 * 299)
    assert len(log) == keep.sum() and log.skipped == (~keep).sum() == 2
    np.testing.assert_allclose(log.timestamps, t_scan[keep], atol=1e-9)
    # odometry interpolated to each scan's stamp equals the planted path (linear in t)
    d = log.odom - motion(log.timestamps)
    d[:, 2] = wrap_angle(d[:, 2])
    assert np.abs(d).max() < 1e-6
    np.testing.assert_array_equal(log.pose, log.odom)
    assert log.true_pose is None
    # base_link → mount (0.3, 0, 90°) → laser (0.1, 0, 0): the laser sits at (0.3, 0.1, 90°)
    np.testing.assert_allclose(log.laser.offset, (0.3, 0.1, math.pi / 2), atol=1e-6)
    assert log.laser.num_beams == 401 and log.laser.max_range == 20.0
    assert log.laser.angle_min == pytest.approx(-2.0, abs=1e-6)
    assert log.laser.angle_increment == pytest.approx(0.01, abs=1e-8)
    # REP 117 / AMCL: inf, NaN, -inf, <= range_min and >= range_max are all no-return (= max range)
    row = log.ranges[5 - 2]
    np.testing.assert_array_equal(row[:6], [20.0] * 6)
    np.testing.assert_allclose(row[6:], ranges[5, 6:], rtol=1e-6)
    np.testing.assert_allclose(log.ranges[:, 6:], ranges[keep][:, 6:], rtol=1e-6)


def test_write_then_read_round_trip_with_truth_and_tf_odometry(tmp_path):
    gm = naive_pf.world_map()
    log, truth = naive_pf.simulate(gm, n_steps=30, seed=2)
    log = dataclasses.replace(log, true_pose=truth,
                              laser=dataclasses.replace(log.laser, offset=(0.25, -0.05, 0.1)))
    for version, tf in ((1, False), (2, False), (1, True)):
        path = tmp_path / f"w{version}{tf}" if version == 2 else tmp_path / f"w{tf}.bag"
        write_rosbag(path, log, version=version, tf=tf)
        back = read_rosbag(path, BagTopics(truth="/ground_truth"))
        assert len(back) == len(log) and back.skipped == 0
        np.testing.assert_allclose(back.timestamps, log.timestamps, atol=1e-9)
        np.testing.assert_allclose(back.odom[:, :2], log.odom[:, :2], atol=1e-9)
        assert np.abs(wrap_angle(back.odom[:, 2] - log.odom[:, 2])).max() < 1e-9
        assert np.abs(wrap_angle(back.true_pose[:, 2] - truth[:, 2])).max() < 1e-9
        np.testing.assert_allclose(back.true_pose[:, :2], truth[:, :2], atol=1e-9)
        np.testing.assert_allclose(back.laser.offset, log.laser.offset, atol=1e-9)
        # float32 in the bag; a 0 m reading is <= range_min (0), no-return on reading as in AMCL
        want = np.where(log.ranges <= 0.0, log.laser.max_range, log.ranges)
        np.testing.assert_allclose(back.ranges, want, rtol=1e-6)
        assert back.params["rosbag_odometry"] == ("/tf odom → base_link" if tf else "/odom")


def test_read_log_dispatches_on_the_name(tmp_path, planted):
    path, _, _ = planted
    assert read_log(path).params["rosbag_scan_topic"] == "/scan"
    gm = naive_pf.world_map()
    log, _ = naive_pf.simulate(gm, n_steps=5, seed=0)
    from dyngrid.io.carmen import write_scanlog

    write_scanlog(tmp_path / "a.log", log)
    assert len(read_log(tmp_path / "a.log")) == 5


def _bag(tmp_path, name, fill):
    path = tmp_path / name
    b = Bag(path, 1)
    fill(b)
    b.close()
    return path


@pytest.mark.parametrize("fill, topics, needle", [
    (lambda b: (b.scan("/front", 1.0, [1.0] * 5), b.scan("/rear", 1.0, [1.0] * 5), b.odom("/odom", 1.0, 0, 0, 0)),
     None, "several sensor_msgs/LaserScan topics (/front, /rear); choose one with --scan-topic"),
    (lambda b: (b.scan("/scan", 1.0, [1.0] * 5), b.odom("/odom", 1.0, 0, 0, 0)),
     BagTopics(scan="/laser"), "--scan-topic: no topic /laser in the bag; its topics: /odom, /scan"),
    (lambda b: (b.scan("/scan", 1.0, [1.0] * 5), b.odom("/odom", 1.0, 0, 0, 0)),
     BagTopics(scan="/odom"), "topic /odom holds nav_msgs/msg/Odometry, not sensor_msgs/msg/LaserScan"),
    (lambda b: (b.odom("/odom", 1.0, 0, 0, 0), b.odom("/odom", 2.0, 0, 0, 0), b.scan("/scan", 1.0, [1.0] * 5),
                b.scan("/scan", 1.5, [1.0] * 5), b.scan("/scan", 1.7, [1.0] * 4)),
     None, "/scan message 3: ranges: beam count changes mid-bag: 4 beams, the first scan had 5"),
    (lambda b: b.scan("/scan", 1.0, [1.0] * 5), None,
     "--odom-topic: no odometry: no nav_msgs/Odometry topic and no odom → base_link transform in /tf"),
    (lambda b: (b.scan("/scan", 1.0, [1.0] * 5, frame="hokuyo"), b.odom("/odom", 0.9, 0, 0, 0),
                b.odom("/odom", 1.1, 0, 0, 0)),
     None, "no static transform from base_link to the scans' frame hokuyo in /tf_static; give the laser's "
           "mounting pose with --laser-offset"),
    (lambda b: (b.scan("/scan", 5.0, [1.0] * 5), b.odom("/odom", 1.0, 0, 0, 0), b.odom("/odom", 2.0, 0, 0, 0)),
     None, "no scan lies within the time span of the odometry"),
])
def test_bad_bags_name_topic_message_and_field(tmp_path, fill, topics, needle):
    path = _bag(tmp_path, "bad.bag", fill)
    with pytest.raises(InputError) as err:
        read_rosbag(path, topics)
    assert needle in str(err.value) and str(err.value).startswith(str(path))


def test_laser_offset_option_replaces_tf_and_not_a_bag_is_an_error(tmp_path):
    path = _bag(tmp_path, "h.bag", lambda b: (b.scan("/scan", 1.0, [1.0] * 5, frame="hokuyo"),
                                            b.odom("/odom", 0.9, 0, 0, 0), b.odom("/odom", 1.1, 0, 0, 0)))
    log = read_rosbag(path, BagTopics(laser_offset=(0.2, 0.0, math.pi)))
    assert log.laser.offset == (0.2, 0.0, math.pi)
    junk = tmp_path / "junk.bag"
    junk.write_text("not a bag\n")
    with pytest.raises(InputError, match="not a readable ROS bag"):
        read_rosbag(junk)


# ------------------------------------------------------------------ CLI
@pytest.fixture(scope="module")
def sim_bag(tmp_path_factory):
    d = tmp_path_factory.mktemp("bagcli")
    gm = naive_pf.world_map()
    save_map(gm, d / "map.yaml")
    log, truth = naive_pf.simulate(gm, n_steps=80, seed=1)
    log = dataclasses.replace(log, true_pose=truth)
    write_rosbag(d / "run.bag", log, version=1)
    return d, log, truth


def test_convert_writes_a_carmen_log_that_reads_back(sim_bag, tmp_path, capsys):
    d, log, truth = sim_bag
    out = tmp_path / "run.log"
    assert main(["convert", str(d / "run.bag"), "--out", str(out), "--truth-topic", "/ground_truth"]) == 0
    msg = capsys.readouterr().err
    assert "80 scans of /scan" in msg and "as FLASER" in msg and "80 TRUEPOS" in msg
    back = read_scanlog(out)
    want = np.where(log.ranges <= 0.0, log.laser.max_range, log.ranges)  # 0 m: <= range_min, no return
    np.testing.assert_allclose(back.ranges, want, atol=6e-4)  # CARMEN writes millimetres
    np.testing.assert_allclose(back.odom[:, :2], log.odom[:, :2], atol=1e-6)
    np.testing.assert_allclose(back.true_pose[:, :2], truth[:, :2], atol=1e-6)
    # a 270° laser mounted sideways is written as ROBOTLASER1 and keeps its geometry
    wide = dataclasses.replace(log, laser=LaserConfig(num_beams=log.num_beams, angle_min=-2.35,
                                                      angle_increment=4.7 / (log.num_beams - 1),
                                                      max_range=log.laser.max_range, offset=(0.1, 0.2, 0.5)))
    write_rosbag(tmp_path / "wide.bag", wide)
    assert main(["convert", str(tmp_path / "wide.bag"), "--out", str(tmp_path / "wide.log")]) == 0
    assert "as ROBOTLASER1" in capsys.readouterr().err
    w = read_scanlog(tmp_path / "wide.log")
    assert w.laser.angle_min == pytest.approx(-2.35, abs=1e-6)
    assert w.laser.angle_increment == pytest.approx(4.7 / (log.num_beams - 1), abs=1e-8)
    np.testing.assert_allclose(w.laser.offset, (0.1, 0.2, 0.5), atol=1e-6)
    np.testing.assert_allclose(w.odom[:, :2], log.odom[:, :2], atol=1e-6)


def test_localize_reads_a_bag(sim_bag, tmp_path):
    d, log, truth = sim_bag
    out, stats = tmp_path / "a.tum", tmp_path / "a.json"
    rc = main(["localize", str(d / "run.bag"), "--map", str(d / "map.yaml"), "--truth-topic", "/ground_truth",
               "--out", str(out), "--stats", str(stats), "--particles", "200", "--beams", "45",
               "--alphas", "0.1,0.1,0.1,0.05", "--update-min-d", "0", "--update-min-a", "0", "--seed", "3"])
    assert rc == 0
    st = json.loads(stats.read_text())
    assert st["updates"] == len(log) and st["success"] and st["rmse_m"] < 0.2
    # the same poses as the reference (--reference BAG with the truth topic): the same run
    stats2 = tmp_path / "b.json"
    rc = main(["localize", str(d / "run.bag"), "--map", str(d / "map.yaml"), "--truth-topic", "/ground_truth",
               "--reference", str(d / "run.bag"), "--out", str(tmp_path / "b.tum"), "--stats", str(stats2),
               "--particles", "200", "--beams", "45", "--alphas", "0.1,0.1,0.1,0.05", "--update-min-d", "0",
               "--update-min-a", "0", "--seed", "3"])
    assert rc == 0 and json.loads(stats2.read_text())["rmse_m"] == st["rmse_m"]


def test_cli_bag_errors_are_one_line(sim_bag, tmp_path, capsys):
    d, log, _ = sim_bag
    from dyngrid.io.carmen import write_scanlog

    write_scanlog(tmp_path / "run.log", log)
    base = ["--map", str(d / "map.yaml"), "--out", str(tmp_path / "x.tum"), "--stats", str(tmp_path / "x.json")]
    cases = [
        (["localize", str(tmp_path / "run.log"), "--scan-topic", "/scan", *base],
         "--scan-topic apply to ROS bags only"),
        (["localize", str(d / "run.bag"), "--scan-topic", "/front", *base], "no topic /front in the bag"),
        (["localize", str(tmp_path / "run.log"), "--reference", str(d / "run.bag"), *base],
         "a ROS bag as reference needs --truth-topic or --pose-topic"),
        (["map", str(d / "run.bag"), "--out", str(tmp_path / "m.yaml"), "--laser-offset", "1,2"],
         "--laser-offset must be 3 comma-separated finite numbers"),
        (["convert", str(tmp_path / "run.log"), "--out", str(tmp_path / "y.log")], "--out must end in .bag"),
        (["convert", str(tmp_path / "run.log"), "--out", str(d / "run.bag")], "exists; the bag writers do not"),
        (["convert", str(d / "run.bag"), "--out", str(tmp_path / "z.log"), "--ros2"], "--ros2 applies to writing"),
    ]
    for argv, needle in cases:
        assert main(argv) == 1
        err = capsys.readouterr().err.strip()
        assert needle in err and err.startswith("dyngrid: error:") and "\n" not in err


def test_convert_carmen_to_bag_and_back_keeps_corrected_poses(tmp_path, capsys):
    gm = naive_pf.world_map()
    log, truth = naive_pf.simulate(gm, n_steps=20, seed=4)
    corrected = dataclasses.replace(log, pose=truth + 0.01)  # a "SLAM-corrected" log: pose != odom
    from dyngrid.io.carmen import write_scanlog

    write_scanlog(tmp_path / "c.log", corrected)
    for argv, path in ((["--out", str(tmp_path / "c.bag")], tmp_path / "c.bag"),
                       (["--out", str(tmp_path / "c2"), "--ros2"], tmp_path / "c2")):
        assert main(["convert", str(tmp_path / "c.log"), *argv]) == 0
        assert "20 scans on /scan" in capsys.readouterr().err
        back = read_rosbag(path, BagTopics(pose="/pose", truth="/ground_truth"))
        carmen = read_scanlog(tmp_path / "c.log")
        np.testing.assert_allclose(back.pose[:, :2], carmen.pose[:, :2], atol=1e-9)
        np.testing.assert_allclose(back.odom[:, :2], carmen.odom[:, :2], atol=1e-9)
        want = np.where(carmen.ranges <= 0.0, carmen.laser.max_range, carmen.ranges)
        np.testing.assert_allclose(back.ranges, want, rtol=1e-6)
        assert back.true_pose is not None
        np.testing.assert_allclose(back.true_pose[:, :2], carmen.true_pose[:, :2], atol=1e-9)


@pytest.mark.data
def test_real_fr079_log_through_a_ros1_bag(shared_data, tmp_path):
    """fr079 (raw: the laser pose in FLASER x y theta, an offset PARAM): CARMEN → ROS 1 bag → ScanLog keeps
    every scan, the laser offset, the odometry, the robot poses and the ranges (float32)."""
    carmen = read_scanlog(shared_data / "fr079" / "fr079.clf.bz2")
    assert carmen.laser.offset[0] != 0.0
    write_rosbag(tmp_path / "fr079.bag", carmen)
    topics = BagTopics(pose="/pose") if not np.array_equal(carmen.pose, carmen.odom) else None
    back = read_rosbag(tmp_path / "fr079.bag", topics)
    assert len(back) == len(carmen) and back.skipped == 0
    np.testing.assert_allclose(back.laser.offset, carmen.laser.offset, atol=1e-9)
    np.testing.assert_allclose(back.timestamps, carmen.timestamps, atol=1e-6)
    for a, b in ((back.odom, carmen.odom), (back.pose, carmen.pose)):
        np.testing.assert_allclose(a[:, :2], b[:, :2], atol=1e-6)
        assert np.abs(wrap_angle(a[:, 2] - b[:, 2])).max() < 1e-6
    mx = carmen.laser.max_range  # at or beyond it: no return in both (CARMEN keeps the value, a bag inf)
    want = np.where((carmen.ranges <= 0.0) | (carmen.ranges >= mx), mx, carmen.ranges)
    np.testing.assert_allclose(back.ranges, want, rtol=1e-6)


def test_learn_reads_bags_like_carmen_logs(tmp_path, capsys):
    """Two sessions (a box present in the second only) as CARMEN logs and as ROS bags learn the same grid."""
    from dyngrid.hmm.dynamic_grid import DynamicGrid
    from dyngrid.io.carmen import write_scanlog

    gm = naive_pf.world_map()
    save_map(gm, tmp_path / "map.yaml")
    paths = {"log": [], "bag": []}
    for k, obstacle in enumerate([None, (slice(40, 50), slice(60, 70))]):
        log, truth = naive_pf.simulate(gm, n_steps=40, seed=10 + k, obstacle=obstacle)
        log = dataclasses.replace(log, timestamps=log.timestamps + 3600.0 * k, true_pose=truth)
        write_scanlog(tmp_path / f"s{k}.log", log)
        write_rosbag(tmp_path / f"s{k}.bag", log)
        paths["log"].append(str(tmp_path / f"s{k}.log"))
        paths["bag"].append(str(tmp_path / f"s{k}.bag"))
    base = ["--map", str(tmp_path / "map.yaml"), "--method", "count"]
    assert main(["learn", *paths["log"], *base, "--out", str(tmp_path / "a.npz")]) == 0
    assert main(["learn", *paths["bag"], "--truth-topic", "/ground_truth", *base, "--out", str(tmp_path / "b.npz")]) == 0
    a, b = DynamicGrid.load(tmp_path / "a.npz"), DynamicGrid.load(tmp_path / "b.npz")
    # ranges differ only by rounding (CARMEN millimetres, bag float32): a handful of end cells at most
    assert np.mean(np.abs(a.stationary - b.stationary) > 1e-3) < 0.005
    # the box that came in the second session is occupied at the end of the data in both
    na, nb = (int((g.occupancy[40:50, 60:70] > 0.5).sum()) for g in (a, b))
    assert na >= 10 and abs(na - nb) <= 2, (na, nb)
    assert (a.occupancy[30:38, 60:70] > 0.5).sum() == 0  # free floor beside it stays free
    # a bag without corrected poses cannot be learned from: one line
    assert main(["learn", paths["bag"][0], *base, "--out", str(tmp_path / "c.npz")]) == 1
    assert "no corrected poses" in capsys.readouterr().err



@settings(max_examples=20, deadline=None)
@given(n=st.integers(2, 50), beams=st.integers(1, 40), version=st.sampled_from([1, 2]),
       offset=st.tuples(st.floats(-1, 1), st.floats(-1, 1), st.floats(-3.1, 3.1)),
       amin=st.floats(-3.1, 0.0), fov=st.floats(0.1, 6.2), seed=st.integers(0, 2**16))
def test_any_scanlog_round_trips_through_a_bag(tmp_path_factory, n, beams, version, offset, amin, fov, seed):
    rng = np.random.default_rng(seed)
    inc = fov / max(beams - 1, 1)
    laser = LaserConfig(num_beams=beams, angle_min=amin, angle_increment=inc, max_range=25.0, offset=offset)
    t = 1_700_000_000.0 + np.cumsum(rng.uniform(0.01, 2.0, n))
    odom = np.column_stack([rng.uniform(-50, 50, (n, 2)), rng.uniform(-np.pi, np.pi, n)])
    ranges = rng.uniform(0.01, 30.0, (n, beams))  # some beyond the maximum: no return
    log = ScanLog(timestamps=t, ranges=ranges, odom=odom, pose=odom.copy(), laser=laser,
                  logger_timestamps=t - t[0])
    path = tmp_path_factory.mktemp("rt") / ("x.bag" if version == 1 else "x")
    write_rosbag(path, log, version=version)
    back = read_rosbag(path)
    assert len(back) == n and back.skipped == 0
    np.testing.assert_allclose(back.timestamps, t, atol=2e-6)  # nanosecond stamps of a 1.7e9 s clock
    np.testing.assert_allclose(back.odom[:, :2], odom[:, :2], atol=1e-9)
    assert np.abs(wrap_angle(back.odom[:, 2] - odom[:, 2])).max() < 1e-9
    np.testing.assert_allclose(back.laser.offset[:2], offset[:2], atol=1e-9)
    assert abs(wrap_angle(back.laser.offset[2] - offset[2])) < 1e-9
    assert back.laser.angle_min == pytest.approx(amin, abs=1e-6)
    np.testing.assert_allclose(back.ranges, np.where(ranges >= 25.0, 25.0, ranges), rtol=1e-6)


def test_map_and_slam_read_a_bag(sim_bag, tmp_path):
    """``dyngrid map`` on the bag (true poses from --truth-topic) gives the map of the CARMEN log; ``dyngrid
    slam`` runs on the bag and writes one pose per scan."""
    from dyngrid.io.carmen import write_scanlog
    from dyngrid.io.mapserver import load_map
    from dyngrid.io.tum import read_tum

    d, log, truth = sim_bag
    write_scanlog(tmp_path / "run.log", log)
    assert main(["map", str(d / "run.bag"), "--truth-topic", "/ground_truth", "--poses", "true", "--resolution",
                 "0.1", "--out", str(tmp_path / "bag.yaml")]) == 0
    assert main(["map", str(tmp_path / "run.log"), "--poses", "true", "--resolution", "0.1",
                 "--out", str(tmp_path / "log.yaml")]) == 0
    a, b = load_map(tmp_path / "bag.yaml"), load_map(tmp_path / "log.yaml")
    assert a.shape == b.shape and a.origin == pytest.approx(b.origin)
    assert np.mean(a.occupied_mask() != b.occupied_mask()) < 0.002  # ranges differ by rounding only
    assert a.occupied_mask().sum() > 100
    assert main(["slam", str(d / "run.bag"), "--max-scans", "20", "--out", str(tmp_path / "slam.tum")]) == 0
    t, p = read_tum(tmp_path / "slam.tum")
    assert t.size == 20 and np.isfinite(p).all()

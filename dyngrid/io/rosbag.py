"""ROS bags (ROS 1 ``.bag``, ROS 2 sqlite3/MCAP) as laser logs, read with the ``rosbags`` package.

A bag becomes the same :class:`~dyngrid.io.scanlog.ScanLog` a CARMEN log does, so every localizer, the mapper
and SLAM read it:

* scans: one ``sensor_msgs/LaserScan`` topic (found automatically when the bag has one), stamped with its
  ``header.stamp``; beam ``i`` at ``angle_min + i·angle_increment`` in the scan's ``header.frame_id``;
* odometry: a ``nav_msgs/Odometry`` topic, or else the ``odom → base`` transforms of ``/tf``, interpolated
  (SE(2)-linearly) to each scan's stamp; scans outside the odometry's time span are dropped and counted in
  ``ScanLog.skipped``;
* the laser's mounting pose in the base frame from ``/tf_static`` (or static transforms in ``/tf``), composed
  along the frame tree and projected onto the plane (x, y, yaw);
* optionally corrected poses (``pose_topic``: what CARMEN's ``x y theta`` holds for a SLAM-corrected log) and
  ground truth (``truth_topic``: CARMEN's TRUEPOS), each ``nav_msgs/Odometry``, ``geometry_msgs/PoseStamped``
  or ``geometry_msgs/PoseWithCovarianceStamped``.

Readings follow REP 117 and ROS AMCL (``nav2_amcl``, ``amcl_node.cpp``): ``+inf``, NaN, readings at or below
``range_min`` and readings at or beyond ``range_max`` are all "no return" (set to the maximum range), since a
LaserScan has no other way to say a beam saw nothing.

Errors name the bag, the topic, the message index (1-based, in the topic) and the field, e.g.
``run.bag: /scan message 17: ranges: beam count changes mid-bag: 541 beams, the first scan had 1081``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from dyngrid.errors import InputError
from dyngrid.geometry import ominus, oplus
from dyngrid.io.scanlog import LaserConfig, ScanLog

SCAN_TYPE = "sensor_msgs/msg/LaserScan"
ODOM_TYPE = "nav_msgs/msg/Odometry"
POSE_TYPES = (ODOM_TYPE, "geometry_msgs/msg/PoseStamped", "geometry_msgs/msg/PoseWithCovarianceStamped")
TF_TYPES = ("tf2_msgs/msg/TFMessage", "tf/msg/tfMessage")
BAG_SUFFIXES = (".bag", ".mcap", ".db3")


def is_rosbag(path: str | Path) -> bool:
    """A ROS 1 ``.bag``, a ROS 2 storage file (``.db3``, ``.mcap``) or a ROS 2 bag directory."""
    p = Path(path)
    return p.suffix.lower() in BAG_SUFFIXES or (p.is_dir() and (p / "metadata.yaml").is_file())


@dataclass(frozen=True)
class BagTopics:
    """Which topics and frames to read; ``None`` means "find it" (see :func:`read_rosbag`)."""

    scan: str | None = None
    odom: str | None = None
    pose: str | None = None
    truth: str | None = None
    base_frame: str | None = None
    odom_frame: str = "odom"
    laser_offset: tuple | None = None


def _frame(name: str) -> str:
    return name[1:] if name.startswith("/") else name


def _stamp(msg) -> float:
    st = msg.header.stamp
    return float(st.sec) + 1e-9 * float(st.nanosec)


def _yaw(q) -> float:
    """Heading of a unit quaternion (rotation about z of its planar projection)."""
    return math.atan2(2.0 * (q.w * q.z + q.x * q.y), 1.0 - 2.0 * (q.y * q.y + q.z * q.z))


def _pose_of(msg, msgtype: str) -> tuple[float, float, float]:
    if msgtype == "geometry_msgs/msg/PoseStamped":
        p = msg.pose
    else:  # Odometry, PoseWithCovarianceStamped: pose.pose
        p = msg.pose.pose
    return (float(p.position.x), float(p.position.y), _yaw(p.orientation))


def _pick(conns: dict, types: tuple, wanted: str | None, what: str, flag: str, path, exclude=()) -> str | None:
    """The topic to read: ``wanted`` if given (checked), else the only topic of ``types``."""
    if wanted is not None:
        if wanted not in conns:
            raise InputError(f"no topic {wanted} in the bag; its topics: {', '.join(sorted(conns)) or 'none'}",
                             path, field=flag)
        if conns[wanted] not in types:
            raise InputError(f"topic {wanted} holds {conns[wanted]}, not {' or '.join(types)}", path, field=flag)
        return wanted
    found = sorted(t for t, ty in conns.items() if ty in types and t not in exclude)
    if len(found) > 1:
        raise InputError(f"several {what} topics ({', '.join(found)}); choose one with {flag}", path, field=flag)
    return found[0] if found else None


class _Tree:
    """Static transforms parent → child (planar poses), for the laser's mounting pose."""

    def __init__(self):
        self.parent: dict[str, tuple[str, np.ndarray]] = {}

    def add(self, tf) -> None:
        t, q = tf.transform.translation, tf.transform.rotation
        self.parent[_frame(tf.child_frame_id)] = (_frame(tf.header.frame_id),
                                                 np.array([t.x, t.y, _yaw(q)], dtype=float))

    def in_root(self, frame: str) -> tuple[str, np.ndarray]:
        """``frame``'s pose in the root of its tree, and that root."""
        pose = np.zeros(3)
        seen = set()
        while frame in self.parent and frame not in seen:
            seen.add(frame)
            up, rel = self.parent[frame]
            pose = oplus(rel, pose)
            frame = up
        return frame, pose

    def relative(self, base: str, child: str) -> np.ndarray | None:
        """Pose of ``child`` in ``base`` (None when the two frames are not connected)."""
        rb, pb = self.in_root(base)
        rc, pc = self.in_root(child)
        if rb != rc:
            return None
        return ominus(pb, pc)


#: Base frame names found without ``--base-frame`` (REP 105's base_link and the footprint frame Nav2 uses).
USUAL_BASE_FRAMES = ("base_link", "base_footprint")
_SAID: set = set()  # (bag, frame) already announced: a bag read again (as its own --reference) says it once


def _find_base(odom_child, odom_t, tf_odom, odom_frame: str, path) -> str:
    """The robot frame when none is given: the Odometry topic's ``child_frame_id``; else the one of
    :data:`USUAL_BASE_FRAMES` that the ``odom_frame`` transforms of ``/tf`` reach (said on stderr); else
    ``base_link``."""
    if odom_child:
        return odom_child
    if odom_t is None:
        kids = sorted({e[0] for e in tf_odom})
        usual = [f for f in USUAL_BASE_FRAMES if f in kids]
        if len(usual) > 1:
            raise InputError(f"/tf has {odom_frame} → {' and '.join(usual)}; choose the robot frame with --base-frame",
                             path, field="--base-frame")
        if usual:
            if (str(path), usual[0]) not in _SAID:
                import sys

                _SAID.add((str(path), usual[0]))
                print(f"dyngrid: info: {path}: base frame {usual[0]} (the {odom_frame} → {usual[0]} transforms of "
                      "/tf; --base-frame chooses another)", file=sys.stderr)
            return usual[0]
    return "base_link"


def read_rosbag(path: str | Path, topics: BagTopics | None = None, *, max_range: float | None = None,
                odom_max_gap: float = 0.5, truth_max_gap: float = 1.0) -> ScanLog:
    """Read one laser's scans of a ROS bag, with odometry, into a :class:`ScanLog` (see the module docstring).

    Parameters
    ----------
    path : str or Path
        A ROS 1 ``.bag``, a ROS 2 bag directory, or its ``.db3`` / ``.mcap`` file.
    topics : BagTopics, optional
        Topics and frames. Unset ones are found: the only ``LaserScan`` topic; the only ``Odometry`` topic
        that is not the pose or truth topic, else the ``odom_frame → base_frame`` transforms of ``/tf``;
        ``base_frame`` from the odometry's ``child_frame_id`` (for ``/tf``: ``base_link`` or ``base_footprint``,
        whichever the ``odom_frame`` transforms reach, else ``base_link``); the laser
        offset from the static transforms ``base_frame → …→ scan frame_id``.
    max_range : float, optional
        No-return threshold [m]; default the first scan's ``range_max``.
    odom_max_gap, truth_max_gap : float
        Odometry (and pose/truth) messages are interpolated to a scan's stamp when the bracketing two lie at
        most this far apart [s].
    """
    try:
        from rosbags.highlevel import AnyReader
        from rosbags.typesys import Stores, get_typestore
    except ImportError:  # pragma: no cover - rosbags is a dependency
        raise InputError("reading ROS bags needs the rosbags package (pip install rosbags)", path) from None
    topics = topics or BagTopics()
    path = Path(path)
    if not path.exists():
        raise InputError("no such bag", path)
    src = path.parent if path.suffix.lower() in (".db3", ".mcap") and (path.parent / "metadata.yaml").is_file() \
        else path
    try:
        reader = AnyReader([src], default_typestore=get_typestore(Stores.ROS2_HUMBLE))
        reader.open()
    except Exception as err:  # rosbags raises its own reader errors for every kind of broken bag
        text = " ".join(str(err).split())  # rosbags' messages span lines (a YAML parser's context)
        raise InputError(f"not a readable ROS bag: {text[:300]}", path) from None
    try:
        return _read(reader, path, topics, max_range, odom_max_gap, truth_max_gap)
    finally:
        reader.close()


def _read(reader, path, topics, max_range, odom_max_gap, truth_max_gap) -> ScanLog:
    conns = {c.topic: c.msgtype for c in reader.connections}
    scan_t = _pick(conns, (SCAN_TYPE,), topics.scan, "sensor_msgs/LaserScan", "--scan-topic", path)
    if scan_t is None:
        raise InputError(f"no sensor_msgs/LaserScan topic; the bag's topics: {', '.join(sorted(conns)) or 'none'}",
                         path, field="--scan-topic")
    pose_t = _pick(conns, POSE_TYPES, topics.pose, "pose", "--pose-topic", path) if topics.pose else None
    truth_t = _pick(conns, POSE_TYPES, topics.truth, "truth", "--truth-topic", path) if topics.truth else None
    odom_t = _pick(conns, (ODOM_TYPE,), topics.odom, "nav_msgs/Odometry", "--odom-topic", path,
                   exclude=(pose_t, truth_t))
    tf_topics = [t for t, ty in conns.items() if ty in TF_TYPES]

    # ---- one pass over the bag
    wanted = {scan_t, odom_t, pose_t, truth_t, *tf_topics} - {None}
    series = {t: ([], []) for t in (odom_t, pose_t, truth_t) if t is not None}
    tf_odom: list = []
    tree = _Tree()
    counts: dict[str, int] = {}
    scans_t, rows, first = [], [], None
    odom_child = None
    base = _frame(topics.base_frame) if topics.base_frame else None
    for conn, bag_ns, raw in reader.messages(connections=[c for c in reader.connections if c.topic in wanted]):
        k = counts[conn.topic] = counts.get(conn.topic, 0) + 1
        where = f"{conn.topic} message {k}"
        try:
            msg = reader.deserialize(raw, conn.msgtype)
        except Exception as err:
            raise InputError(f"cannot decode {conn.msgtype}: {err}", path, field=where) from None
        if conn.topic == scan_t:
            r = np.asarray(msg.ranges, dtype=np.float64)
            geom = (float(msg.angle_min), float(msg.angle_increment), float(msg.range_min), float(msg.range_max),
                    _frame(msg.header.frame_id))
            if first is None:
                if r.size == 0:
                    raise InputError("a scan without ranges", path, field=f"{where}: ranges")
                first = geom
            elif r.size != rows[0].size:
                raise InputError(f"beam count changes mid-bag: {r.size} beams, the first scan had {rows[0].size}",
                                 path, field=f"{where}: ranges")
            elif abs(geom[0] - first[0]) > 1e-6 or abs(geom[1] - first[1]) > 1e-9:
                raise InputError(f"scan angles change mid-bag: angle_min {geom[0]:.6f}, angle_increment "
                                 f"{geom[1]:.6g}, the first scan had {first[0]:.6f}, {first[1]:.6g}",
                                 path, field=f"{where}: angle_min")
            t = _stamp(msg)
            scans_t.append(t if t > 0 else bag_ns * 1e-9)
            rows.append(r)
        elif conn.topic in series:
            ts, ps = series[conn.topic]
            ts.append(_stamp(msg))
            ps.append(_pose_of(msg, conn.msgtype))
            if conn.topic == odom_t and odom_child is None:
                odom_child = _frame(msg.child_frame_id)
        else:  # tf
            static = conn.topic.endswith("tf_static")
            for tf in msg.transforms:
                child, parent = _frame(tf.child_frame_id), _frame(tf.header.frame_id)
                if static or (parent != topics.odom_frame and child not in tree.parent):
                    tree.add(tf)
                if not static and parent == topics.odom_frame:
                    tr, q = tf.transform.translation, tf.transform.rotation
                    tf_odom.append((child, _stamp(tf), float(tr.x), float(tr.y), _yaw(q)))
    if not rows:
        raise InputError(f"topic {scan_t} has no messages", path, field="--scan-topic")

    # ---- odometry
    if base is None:
        base = _find_base(odom_child, odom_t, tf_odom, topics.odom_frame, path)
    if odom_t is not None:
        t_o = np.asarray(series[odom_t][0], float)
        p_o = np.asarray(series[odom_t][1], float)
        odom_src = odom_t
    else:
        mine = [e for e in tf_odom if e[0] == base]
        if not mine:
            kids = sorted({e[0] for e in tf_odom})
            raise InputError(f"no odometry: no nav_msgs/Odometry topic and no {topics.odom_frame} → {base} "
                             f"transform in /tf" + (f" (it has {topics.odom_frame} → {', '.join(kids)}; "
                                                    f"choose with --base-frame)" if kids else ""),
                             path, field="--odom-topic")
        t_o = np.array([e[1] for e in mine])
        p_o = np.array([e[2:] for e in mine])
        odom_src = f"/tf {topics.odom_frame} → {base}"
    if t_o.size == 0:
        raise InputError(f"odometry topic {odom_t} has no messages", path, field="--odom-topic")

    from dyngrid.io.carmen import _interpolate_poses

    t = np.asarray(scans_t, float)
    order = np.argsort(t, kind="stable")
    t = t[order]
    ranges = np.vstack(rows)[order]
    odom = _interpolate_poses(t_o, p_o, t, odom_max_gap)
    keep = np.all(np.isfinite(odom), axis=1)
    if not keep.any():
        raise InputError(f"no scan lies within the time span of the odometry ({odom_src}, "
                         f"{t_o.min():.3f}–{t_o.max():.3f} s; scans {t.min():.3f}–{t.max():.3f} s)", path,
                         field="--odom-topic")

    def along(topic):
        if topic is None:
            return None
        ts, ps = series[topic]
        if not ts:
            raise InputError(f"topic {topic} has no messages", path)
        return _interpolate_poses(np.asarray(ts, float), np.asarray(ps, float), t, truth_max_gap)

    pose = along(pose_t)
    truth = along(truth_t)
    if pose is not None:  # a scan needs its corrected pose as much as its odometry (CARMEN x y theta)
        keep &= np.all(np.isfinite(pose), axis=1)
        if not keep.any():
            raise InputError(f"no scan has both odometry and a pose from {pose_t} within {truth_max_gap} s",
                             path, field="--pose-topic")

    # ---- laser geometry and mounting
    angle_min, angle_inc, range_min, range_max, laser_frame = first
    if max_range is None:
        max_range = range_max
    if not (max_range > 0 and math.isfinite(max_range)):
        raise InputError(f"max range must be positive and finite, got {max_range}", path,
                         field=f"{scan_t} message 1: range_max")
    if topics.laser_offset is not None:
        offset = tuple(float(v) for v in topics.laser_offset)
    elif laser_frame in ("", base):
        offset = (0.0, 0.0, 0.0)
    else:
        rel = tree.relative(base, laser_frame)
        if rel is None:
            raise InputError(f"no static transform from {base} to the scans' frame {laser_frame} in /tf_static; "
                             f"give the laser's mounting pose with --laser-offset X,Y,THETA", path,
                             field="--laser-offset")
        offset = tuple(float(v) for v in rel)
    bad = ~np.isfinite(ranges) | (ranges <= range_min) | (ranges >= max_range)
    ranges = np.where(bad, max_range, ranges)

    sel = np.flatnonzero(keep)
    params = {"rosbag_scan_topic": scan_t, "rosbag_odometry": odom_src, "rosbag_base_frame": base,
              "rosbag_laser_frame": laser_frame}
    return ScanLog(
        timestamps=t[sel], ranges=ranges[sel], odom=odom[sel],
        pose=(pose[sel] if pose is not None else odom[sel].copy()),
        laser=LaserConfig(num_beams=int(ranges.shape[1]), angle_min=angle_min, angle_increment=angle_inc,
                          max_range=float(max_range), offset=offset),
        stamp_strings=[f"{v:.6f}" for v in t[sel]], logger_timestamps=t[sel].copy(),
        true_pose=truth[sel] if truth is not None else None, params=params, source=str(path),
        lines=(order[sel] + 1).astype(np.int64), skipped=int((~keep).sum()))


# --------------------------------------------------------------------------------------------- writer
def write_rosbag(path: str | Path, log: ScanLog, *, version: int = 1, scan_topic: str = "/scan",
                 odom_topic: str = "/odom", truth_topic: str = "/ground_truth", pose_topic: str = "/pose",
                 base_frame: str = "base_link",
                 laser_frame: str = "laser", odom_frame: str = "odom", tf: bool = False) -> None:
    """Write a :class:`ScanLog` as a ROS bag (``version=1``: a ROS 1 ``.bag`` file; ``2``: a ROS 2 sqlite3 bag
    directory), so ROS tools (AMCL, slam_toolbox, rviz) replay dyngrid's simulated sessions.

    ``scan_topic``: ``sensor_msgs/LaserScan`` in ``laser_frame``, no-return readings as ``+inf`` (REP 117);
    ``odom_topic``: ``nav_msgs/Odometry`` ``odom_frame → base_frame`` at every scan (or, with ``tf=True``,
    those transforms on ``/tf`` instead); ``/tf_static``: ``base_frame → laser_frame`` (the laser offset);
    ``truth_topic``: ``geometry_msgs/PoseStamped`` in ``map`` where the log has true poses; ``pose_topic``: the
    log's corrected poses (``PoseStamped`` in ``map``) when they differ from its odometry (a SLAM-corrected
    log).  Bag time is each scan's stamp.
    """
    from rosbags.typesys import Stores, get_typestore, get_types_from_msg

    if version not in (1, 2):
        raise ValueError(f"version must be 1 or 2, got {version}")
    ts = get_typestore(Stores.ROS1_NOETIC if version == 1 else Stores.ROS2_HUMBLE)
    if "tf2_msgs/msg/TFMessage" not in ts.types:
        ts.register(get_types_from_msg("geometry_msgs/TransformStamped[] transforms", "tf2_msgs/msg/TFMessage"))
    T = ts.types
    ros1 = version == 1
    seq = [0]

    def header(t, frame):
        sec = int(math.floor(t))
        stamp = T["builtin_interfaces/msg/Time"](sec=sec, nanosec=int(round((t - sec) * 1e9)) % 1_000_000_000)
        if ros1:
            seq[0] += 1
            return T["std_msgs/msg/Header"](seq=seq[0], stamp=stamp, frame_id=frame)
        return T["std_msgs/msg/Header"](stamp=stamp, frame_id=frame)

    def quat(yaw):
        return T["geometry_msgs/msg/Quaternion"](x=0.0, y=0.0, z=math.sin(yaw / 2), w=math.cos(yaw / 2))

    def vec(x, y):
        return T["geometry_msgs/msg/Vector3"](x=float(x), y=float(y), z=0.0)

    def pose(p):
        return T["geometry_msgs/msg/Pose"](position=T["geometry_msgs/msg/Point"](x=float(p[0]), y=float(p[1]), z=0.0),
                                           orientation=quat(float(p[2])))

    def transform(t, parent, child, p):
        return T["geometry_msgs/msg/TransformStamped"](
            header=header(t, parent), child_frame_id=child,
            transform=T["geometry_msgs/msg/Transform"](translation=vec(p[0], p[1]), rotation=quat(float(p[2]))))

    def ser(msg):
        return ts.serialize_ros1(msg, msg.__msgtype__) if ros1 else ts.serialize_cdr(msg, msg.__msgtype__)

    las = log.laser
    n = log.num_beams
    zero6 = np.zeros(36, dtype=np.float64)
    from dyngrid.io.outputs import atomic_slot

    with atomic_slot(path) as tmp:
        if ros1:
            from rosbags.rosbag1 import Writer

            writer = Writer(tmp)
        else:
            from rosbags.rosbag2 import Writer

            writer = Writer(tmp, version=9)
        with writer as w:
            def conn(topic, msgtype, **kw):
                if ros1 and "latching" in kw:
                    return w.add_connection(topic, msgtype, typestore=ts, latching=kw["latching"])
                return w.add_connection(topic, msgtype, typestore=ts)

            c_scan = conn(scan_topic, SCAN_TYPE)
            c_odom = conn("/tf" if tf else odom_topic, "tf2_msgs/msg/TFMessage" if tf else ODOM_TYPE)
            c_static = conn("/tf_static", "tf2_msgs/msg/TFMessage", latching=1)
            c_truth = conn(truth_topic, "geometry_msgs/msg/PoseStamped") if log.true_pose is not None else None
            corrected = not np.array_equal(log.pose, log.odom)
            c_pose = conn(pose_topic, "geometry_msgs/msg/PoseStamped") if corrected else None
            t0 = float(log.timestamps[0])
            w.write(c_static, int(round(t0 * 1e9)), ser(T["tf2_msgs/msg/TFMessage"](
                transforms=[transform(t0, base_frame, laser_frame, las.offset)])))
            for i in range(len(log)):
                t = float(log.timestamps[i])
                ns = int(round(t * 1e9))
                if tf:
                    w.write(c_odom, ns, ser(T["tf2_msgs/msg/TFMessage"](
                        transforms=[transform(t, odom_frame, base_frame, log.odom[i])])))
                else:
                    w.write(c_odom, ns, ser(T[ODOM_TYPE](
                        header=header(t, odom_frame), child_frame_id=base_frame,
                        pose=T["geometry_msgs/msg/PoseWithCovariance"](pose=pose(log.odom[i]), covariance=zero6),
                        twist=T["geometry_msgs/msg/TwistWithCovariance"](
                            twist=T["geometry_msgs/msg/Twist"](linear=vec(0, 0), angular=vec(0, 0)),
                            covariance=zero6))))
                r = np.asarray(log.ranges[i], dtype=np.float32)
                r = np.where(r >= las.max_range, np.float32(np.inf), r).astype(np.float32)
                w.write(c_scan, ns, ser(T[SCAN_TYPE](
                    header=header(t, laser_frame), angle_min=float(las.angle_min),
                    angle_max=float(las.angle_min + las.angle_increment * (n - 1)),
                    angle_increment=float(las.angle_increment), time_increment=0.0, scan_time=0.0, range_min=0.0,
                    range_max=float(las.max_range), ranges=r, intensities=np.zeros(0, dtype=np.float32))))
                if c_pose is not None:
                    w.write(c_pose, ns, ser(T["geometry_msgs/msg/PoseStamped"](header=header(t, "map"),
                                                                               pose=pose(log.pose[i]))))
                if c_truth is not None and np.all(np.isfinite(log.true_pose[i])):
                    w.write(c_truth, ns, ser(T["geometry_msgs/msg/PoseStamped"](
                        header=header(t, "map"), pose=pose(log.true_pose[i]))))

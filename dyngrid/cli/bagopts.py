"""The ROS bag options shared by the commands that read logs (``localize``, ``map``, ``slam``, ``learn``, ``convert``).

Imports nothing heavy, so ``--help`` stays instant.
"""

from __future__ import annotations

OPTIONS = ("scan_topic", "odom_topic", "pose_topic", "truth_topic", "base_frame", "odom_frame", "laser_offset")


def add_bag_arguments(p) -> None:
    g = p.add_argument_group(
        "ROS bag input", "when LOG is a ROS 1 .bag, a ROS 2 bag directory, .db3 or .mcap (REP 117 readings: inf, "
                         "NaN, <= range_min and >= range_max are no-return beams, as in ROS AMCL)")
    g.add_argument("--scan-topic", default=None, help="sensor_msgs/LaserScan topic (default: the only one)")
    g.add_argument("--odom-topic", default=None,
                   help="nav_msgs/Odometry topic (default: the only one, else the odom -> base transforms of /tf)")
    g.add_argument("--pose-topic", default=None,
                   help="corrected robot poses (Odometry, PoseStamped or PoseWithCovarianceStamped), as a "
                        "SLAM-corrected log holds them (default: the odometry)")
    g.add_argument("--truth-topic", default=None, help="ground-truth poses (as CARMEN TRUEPOS)")
    g.add_argument("--base-frame", default=None,
                   help="robot frame (default: the odometry's child_frame_id, else base_link or base_footprint, "
                        "whichever the odom frame's transforms in /tf reach)")
    g.add_argument("--odom-frame", default=None,
                   help="odometry frame whose transforms in /tf give the odometry when there is no Odometry topic "
                        "(default odom)")
    g.add_argument("--laser-offset", default=None, metavar="X,Y,THETA",
                   help="laser pose in the base frame (default: from /tf_static)")


def given_options(args) -> dict:
    """The bag options set on the command line (attribute name → value)."""
    return {k: getattr(args, k) for k in OPTIONS if getattr(args, k, None) is not None}


def flags(given) -> str:
    """``--scan-topic, --laser-offset`` for the attribute names in ``given``."""
    return ", ".join("--" + k.replace("_", "-") for k in given)


def bag_topics(args, logs=None):
    """The :class:`~dyngrid.io.rosbag.BagTopics` of ``args`` (None when no bag option is given); bag options
    with a CARMEN log among ``logs`` (default ``[args.log]``) are an :class:`~dyngrid.errors.OptionError`."""
    from dyngrid.cli.options import numbers
    from dyngrid.errors import OptionError
    from dyngrid.io.rosbag import BagTopics, is_rosbag

    given = given_options(args)
    if not given:
        return None
    for log in ([args.log] if logs is None else logs):
        if not is_rosbag(log):
            raise OptionError(f"{flags(given)} apply to ROS bags only; {log} is read as a CARMEN log")
    offset = None
    if "laser_offset" in given:
        offset = tuple(numbers(given["laser_offset"], "--laser-offset"))
    return BagTopics(scan=given.get("scan_topic"), odom=given.get("odom_topic"), pose=given.get("pose_topic"),
                     truth=given.get("truth_topic"), base_frame=given.get("base_frame"),
                     odom_frame=given.get("odom_frame", "odom").lstrip("/"), laser_offset=offset)  # tf2's names

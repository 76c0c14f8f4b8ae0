"""``dyngrid convert BAG --out LOG``: a ROS bag as a CARMEN log, for the commands and tools that read CARMEN."""

from __future__ import annotations

from dyngrid.cli.bagopts import add_bag_arguments


def add_parser(subparsers):
    p = subparsers.add_parser(
        "convert", help="convert a ROS bag (LaserScan + odometry) into a CARMEN log",
        description="Read one sensor_msgs/LaserScan topic of a ROS 1 or ROS 2 bag with its odometry (a "
                    "nav_msgs/Odometry topic or /tf), the laser's mounting pose (/tf_static) and optionally "
                    "corrected or ground-truth poses, and write a CARMEN log: FLASER for a 180-degree laser "
                    "mounted facing forward, ROBOTLASER1 otherwise; ODOM records, and TRUEPOS from "
                    "--truth-topic. 'dyngrid learn', 'dyngrid experiment' and other CARMEN tools then read it.")
    p.add_argument("log", metavar="BAG", help="ROS bag: .bag, a ROS 2 bag directory, .db3 or .mcap")
    p.add_argument("--out", required=True, help="CARMEN log to write (.log, .gz or .bz2)")
    p.add_argument("--max-range", type=float, default=None,
                   help="readings at or beyond this [m] are no-return (default: the scans' range_max)")
    add_bag_arguments(p)
    p.set_defaults(func=run)
    return p


def run(args) -> int:
    import sys

    import numpy as np

    from dyngrid.cli.bagopts import bag_topics
    from dyngrid.errors import OptionError
    from dyngrid.io.carmen import flaser_layout, write_scanlog
    from dyngrid.io.rosbag import is_rosbag, read_rosbag

    if not is_rosbag(args.log):
        raise OptionError(f"{args.log} is not a ROS bag (.bag, a ROS 2 bag directory, .db3 or .mcap)")
    log = read_rosbag(args.log, bag_topics(args), max_range=args.max_range)
    kind = "FLASER" if flaser_layout(log.laser) else "ROBOTLASER1"
    write_scanlog(args.out, log, kind=kind)
    span = float(log.timestamps[-1] - log.timestamps[0])
    truth = "" if log.true_pose is None else f", {int(np.isfinite(log.true_pose).all(axis=1).sum())} TRUEPOS"
    print(f"{args.out}: {len(log)} scans of {log.params['rosbag_scan_topic']} over {span:.1f} s as {kind} "
          f"({log.num_beams} beams, max range {log.laser.max_range:g} m, laser at "
          f"{', '.join(f'{v:.3f}' for v in log.laser.offset)} in {log.params['rosbag_base_frame']}), odometry "
          f"from {log.params['rosbag_odometry']}{truth}; {log.skipped} scans outside the odometry dropped",
          file=sys.stderr)
    return 0

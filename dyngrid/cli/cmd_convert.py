"""``dyngrid convert BAG --out LOG``: a ROS bag as a CARMEN log, for the commands and tools that read CARMEN;
``dyngrid convert LOG --out BAG``: a CARMEN log as a ROS bag, for ROS tools (AMCL, rviz, slam_toolbox)."""

from __future__ import annotations

from dyngrid.cli.bagopts import add_bag_arguments


def add_parser(subparsers):
    p = subparsers.add_parser(
        "convert", help="convert a ROS bag (LaserScan + odometry) into a CARMEN log, or back",
        description="Read one sensor_msgs/LaserScan topic of a ROS 1 or ROS 2 bag with its odometry (a "
                    "nav_msgs/Odometry topic or /tf), the laser's mounting pose (/tf_static) and optionally "
                    "corrected or ground-truth poses, and write a CARMEN log: FLASER for a 180-degree laser "
                    "mounted facing forward, ROBOTLASER1 otherwise; ODOM records, and TRUEPOS from "
                    "--truth-topic. 'dyngrid learn', 'dyngrid experiment' and other CARMEN tools then read it. "
                    "Given a CARMEN log instead, write it as a ROS bag (a ROS 1 .bag, or with --ros2 a ROS 2 "
                    "bag directory): /scan (LaserScan), /odom (Odometry), /tf_static (base_link -> laser) and "
                    "/ground_truth (PoseStamped, from TRUEPOS).")
    p.add_argument("log", metavar="IN", help="ROS bag (.bag, a ROS 2 bag directory, .db3, .mcap) or CARMEN log")
    p.add_argument("--out", required=True,
                   help="CARMEN log to write (.log, .gz or .bz2) for a bag; the bag to write for a CARMEN log")
    p.add_argument("--ros2", action="store_true", help="CARMEN to bag: write a ROS 2 (sqlite3) bag directory")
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
    from dyngrid.io.outputs import CARMEN, Output, check_outputs
    from dyngrid.io.rosbag import is_rosbag, read_rosbag

    to_bag = not is_rosbag(args.log)
    if to_bag and args.ros2:
        out = Output("--out", args.out, None, kind="dir")
    else:
        out = Output("--out", args.out, None if to_bag else CARMEN)  # _to_bag checks .bag
    check_outputs([out], [("IN", args.log)])
    if to_bag:
        return _to_bag(args)
    if args.ros2:
        raise OptionError("--ros2 applies to writing a bag; IN is a bag already")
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


def _to_bag(args) -> int:
    import sys
    from pathlib import Path

    import numpy as np

    from dyngrid.cli.bagopts import flags, given_options
    from dyngrid.errors import OptionError
    from dyngrid.io.carmen import read_scanlog
    from dyngrid.io.rosbag import write_rosbag

    given = given_options(args)
    if given:
        raise OptionError(f"{flags(given)} apply to reading a ROS bag; {args.log} is read as a CARMEN log")
    out = Path(args.out)
    if args.ros2 == (out.suffix.lower() == ".bag"):
        raise OptionError("--out must end in .bag for a ROS 1 bag, or name a directory with --ros2 for ROS 2"
                          if not args.ros2 else "--ros2 writes a bag directory; --out must not end in .bag")
    if out.exists():
        raise OptionError(f"{out} exists; the bag writers do not overwrite")
    log = read_scanlog(args.log, max_range=args.max_range)
    write_rosbag(out, log, version=2 if args.ros2 else 1)
    truth = 0 if log.true_pose is None else int(np.isfinite(log.true_pose).all(axis=1).sum())
    print(f"{out}: {len(log)} scans on /scan, /odom, /tf_static, {truth} poses on /ground_truth "
          f"(ROS {2 if args.ros2 else 1})", file=sys.stderr)
    return 0

"""``dyngrid map``: occupancy grid (log-odds, known poses) from a CARMEN log, written as map_server YAML + PGM."""

from __future__ import annotations

from dyngrid.cli.bagopts import add_bag_arguments


def add_parser(subparsers):
    p = subparsers.add_parser(
        "map", help="build an occupancy grid map from a log with known poses",
        description="Log-odds occupancy mapping with known poses (Probabilistic Robotics, Table 9.1) from a "
                    "CARMEN log: a corrected log's poses, or TRUEPOS for simulated logs. Writes ROS "
                    "map_server YAML + PGM.")
    p.add_argument("log", help="CARMEN log (.log, .gz, .bz2) or ROS bag (.bag, ROS 2 bag directory, .db3, .mcap)")
    p.add_argument("--out", required=True, help="output map YAML (the PGM is written next to it)")
    p.add_argument("--resolution", type=float, default=0.05, help="cell size [m] (default 0.05)")
    p.add_argument("--poses", choices=("pose", "true", "odom"), default="pose",
                   help="poses to map with: pose = the laser messages' (corrected) poses, true = TRUEPOS, "
                        "odom = raw odometry (default pose)")
    p.add_argument("--max-range", type=float, default=None,
                   help="readings at or beyond this [m] are no-return beams (default: the laser's maximum)")
    p.add_argument("--miss-range", type=float, default=0.0,
                   help="no-return beams free this many metres (default 0: real no-return readings mostly "
                        "leave through windows and doors)")
    p.add_argument("--margin", type=float, default=1.0, help="margin around the observed area [m]")
    p.add_argument("--mode", choices=("trinary", "scale"), default="trinary",
                   help="map_server mode of the written map (default trinary)")
    p.add_argument("--png", default=None, help="also save a picture of the map to this PNG")
    p.add_argument("--lenient", action="store_true", help="skip (and count) malformed log lines")
    add_bag_arguments(p)
    p.set_defaults(func=run)
    return p


def run(args) -> int:
    import time

    from dyngrid.cli.bagopts import bag_topics
    from dyngrid.io.logs import read_log
    from dyngrid.io.mapserver import save_map
    from dyngrid.cli.options import real
    from dyngrid.io.outputs import PNG, Output, check_outputs, map_outputs
    from dyngrid.mapping.occupancy import MappingOptions, build_occupancy_map

    from dyngrid.limits import MAX_COORDINATE_M

    real(args.resolution, "--resolution", 0.0, MAX_COORDINATE_M, open_lo=True)  # lengths [m]
    real(args.max_range, "--max-range", 0.0, MAX_COORDINATE_M, open_lo=True)
    real(args.miss_range, "--miss-range", 0.0, MAX_COORDINATE_M)
    real(args.margin, "--margin", 0.0, MAX_COORDINATE_M)
    check_outputs([*map_outputs("--out", args.out), Output("--png", args.png, PNG)], [("LOG", args.log)])
    t0 = time.perf_counter()
    log = read_log(args.log, lenient=args.lenient, topics=bag_topics(args))
    t1 = time.perf_counter()
    opt = MappingOptions(resolution=args.resolution, max_range=args.max_range, miss_range=args.miss_range,
                         margin=args.margin)
    gm = build_occupancy_map(log, poses=args.poses, options=opt)
    t2 = time.perf_counter()
    save_map(gm, args.out, mode=args.mode)
    if args.png:
        save_map_png(gm, args.png, title=f"{args.log} ({args.resolution:g} m)")
    known = int(gm.known_mask().sum())
    print(f"{args.out}: {gm.width} x {gm.height} cells at {gm.resolution:g} m, {known} observed, "
          f"{int(gm.occupied_mask().sum())} occupied; {len(log)} scans read in {t1 - t0:.1f} s, "
          f"mapped in {t2 - t1:.1f} s")
    return 0


def save_map_png(gm, path, title=None):
    """Grey map picture: white free, black occupied, mid-grey unknown, y up, axes in metres."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import numpy as np

    img = np.where(np.isfinite(gm.prob), 1.0 - gm.prob, 0.8)
    h, w = gm.shape
    fig, ax = plt.subplots(figsize=(min(12, 2 + w / 80), min(12, 2 + h / 80)), dpi=100)
    ax.imshow(img, cmap="gray", vmin=0, vmax=1, origin="lower", extent=gm.extent, interpolation="nearest")
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    if title:
        ax.set_title(title, fontsize=9)
    fig.tight_layout()
    from dyngrid.io.outputs import save_figure

    save_figure(fig, path)
    plt.close(fig)

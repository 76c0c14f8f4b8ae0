"""``dyngrid simulate parking-lot|world``: simulated logs and ground-truth maps of a changing place."""

from __future__ import annotations


def add_parser(subparsers):
    p = subparsers.add_parser(
        "simulate", help="simulate a day of sessions in a changing place (logs + ground-truth maps)",
        description="Simulate sessions of a robot in a changing place: CARMEN logs (ODOM, FLASER with the "
                    "odometry pose, TRUEPOS), the ground-truth map of each session, the static map and a "
                    "manifest.json.  Same seed, same bytes.")
    sub = p.add_subparsers(dest="what", metavar="WHAT")
    pl = sub.add_parser("parking-lot", help="the built-in 37 m x 46 m parking lot, hourly sessions",
                        description="The built-in parking-lot day (72 spots, cars arriving 8-9:30 from the "
                                    "entrance corner, leaving from 16:00). Reduced day for a demo: "
                                    "--sessions 3 --duration 60.")
    pl.add_argument("--out", required=True, help="output directory")
    pl.add_argument("--reduced", action="store_true",
                    help="the demo's reduced day: 3 sessions of 60 s at 8:00, 13:00 and 18:00 (sets "
                         "--sessions 3 --start-hour 8 --every 5 --duration 60)")
    pl.add_argument("--sessions", type=int, default=12, help="number of sessions (default 12)")
    pl.add_argument("--every", type=float, default=1.0, help="hours between sessions (default 1)")
    pl.add_argument("--start-hour", type=float, default=7.0, help="hour at which the day's sessions begin (default 7)")
    pl.add_argument("--duration", type=float, default=180.0,
                    help="target session length [s] (default 180: ~850 scans at 5 Hz, ~130 m)")
    pl.add_argument("--max-range", type=float, default=30.0, help="laser max range [m] (default 30)")
    pl.add_argument("--seed", type=int, default=0, help="random seed (default 0)")
    pl.add_argument("--days", type=int, default=1,
                    help="simulate this many days from Monday 2026-06-01, the sessions at the same hours each "
                         "day, files named dDD_<session> (default 1: the single day). Weekdays draw their own "
                         "arrival peak and volume, 12 regulars park on their own spots every weekday, weekends "
                         "have few cars")
    pl.add_argument("--write-world", metavar="YAML",
                    help="also write the lot as a world file (for 'dyngrid simulate world')")
    pl.add_argument("--quiet", action="store_true")
    pl.set_defaults(func=run)
    pw = sub.add_parser("world", help="a world described in a YAML file (see maps/*.yaml)")
    pw.add_argument("world", help="world YAML")
    pw.add_argument("--out", required=True, help="output directory")
    pw.add_argument("--seed", type=int, default=0, help="random seed (default 0)")
    pw.add_argument("--days", type=int, default=1,
                    help="simulate this many days from the world's start_date, the sessions at the same hours "
                         "each day, per-day 'present' schedules resolved for each date (default 1)")
    pw.add_argument("--quiet", action="store_true")
    pw.set_defaults(func=run)
    p.set_defaults(func=lambda args: (p.print_help(), 2)[1])
    return p


def run(args) -> int:
    import time

    from dyngrid.cli.options import seed
    from dyngrid.errors import OptionError
    from dyngrid.io.outputs import WORLD_YAML, Output, check_outputs

    seed(args.seed)
    from dyngrid.sim.day import MAX_DAYS

    if not 1 <= args.days <= MAX_DAYS:
        raise OptionError(f"--days must lie in 1..{MAX_DAYS}, got {args.days}")
    check_outputs([Output("--out", args.out, kind="dir"),
                   Output("--write-world", getattr(args, "write_world", None), WORLD_YAML)],
                  [("WORLD", getattr(args, "world", None))])
    if args.what == "parking-lot":
        if args.reduced:
            args.sessions, args.start_hour, args.every, args.duration = 3, 8.0, 5.0, 60.0
        if args.sessions < 1:
            raise OptionError("--sessions must be >= 1")
        if not args.every > 0:
            raise OptionError("--every must be positive")
        if not (0 <= args.start_hour and args.start_hour + (args.sessions - 1) * args.every < 24):
            raise OptionError("the sessions (from --start-hour, --every hours) must all start before midnight")
        if not args.duration > 0 or not args.max_range > 0:
            raise OptionError("--duration and --max-range must be positive")
        from dyngrid.sim.parking import parking_lot_dict
        from dyngrid.sim.world import world_from_dict

        doc = parking_lot_dict(args.sessions, args.start_hour, args.duration, args.max_range,
                               every=args.every, days=args.days)
        if args.write_world:
            import yaml

            from dyngrid.io.outputs import atomic_open

            with atomic_open(args.write_world, "w") as fh:
                fh.write("# The built-in parking lot of 'dyngrid simulate parking-lot' as a world file.\n")
                yaml.safe_dump(doc, fh, sort_keys=False, default_flow_style=None, width=110)
        world = world_from_dict(doc, None)
    else:
        from dyngrid.sim.world import load_world

        world = load_world(args.world)
    from dyngrid.sim.day import simulate_days

    t0 = time.perf_counter()
    say = None if args.quiet else print
    man = simulate_days(world, args.out, args.days, seed=args.seed, progress=say)
    if not args.quiet:
        n = sum(s["scans"] for s in man["sessions"])
        days = f" over {args.days} days" if args.days > 1 else ""
        print(f"{len(man['sessions'])} sessions{days}, {n} scans written to {args.out} in "
              f"{time.perf_counter() - t0:.1f} s (manifest.json)")
    return 0

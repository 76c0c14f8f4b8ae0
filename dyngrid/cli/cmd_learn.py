"""``dyngrid learn``: learn a dynamic occupancy grid (per-cell HMM rates) from sessions with corrected poses."""

from __future__ import annotations

from dyngrid.cli.bagopts import add_bag_arguments


def add_parser(subparsers):
    p = subparsers.add_parser(
        "learn", help="learn a dynamic occupancy grid (per-cell HMM) from sessions of one place",
        description="Ray trace every scan of every session from its corrected pose (TRUEPOS or a corrected "
                    "log), then learn each cell's entry and exit rates [1/s] by Baum-Welch EM (exact, "
                    "continuous time) or by counting state changes between sessions. Writes a .npz "
                    "(see dyngrid.hmm.dynamic_grid).")
    p.add_argument("logs", nargs="+", metavar="LOG",
                   help="CARMEN logs or ROS bags of the sessions, or a directory with a manifest.json "
                        "(simulated day)")
    p.add_argument("--map", required=True, help="static map YAML: gives the grid (and the prior of unseen cells)")
    p.add_argument("--out", required=True, help="output .npz")
    p.add_argument("--method", default="em", choices=("em", "count"), help="estimator of the rates (default em)")
    p.add_argument("--model", default="hmm", choices=("hmm", "periodic"),
                   help="cell model: hmm, the homogeneous two-state HMM (default); periodic, also FreMEn's "
                        "time-of-day/day-of-week model p(t) = p0 + sum a_k cos(w_k t - phi_k) per cell, "
                        "periods of a week and its harmonics (a day, 12 h, ...), stored with the rates "
                        "(docs/lifelong.md)")
    p.add_argument("--components", type=int, default=None,
                   help="periodic: most components per cell (default 3)")
    p.add_argument("--min-cycles", type=float, default=None,
                   help="periodic: a period is a candidate for a cell only if its sessions span this many "
                        "periods (default 1)")
    p.add_argument("--exclude", action="append", default=[], metavar="LOG",
                   help="leave this session out (path, file name or session name; repeatable)")
    p.add_argument("--poses", default="auto", choices=("auto", "true", "pose"),
                   help="auto: TRUEPOS when present, else the log's poses if they differ from odometry")
    p.add_argument("--h-o", type=float, default=0.9, help="P(hit | occupied) (default 0.9)")
    p.add_argument("--h-f", type=float, default=0.1, help="P(hit | free) (default 0.1)")
    p.add_argument("--prior-rate", type=float, default=1.0 / 86400.0,
                   help="prior mean of both rates [1/s] (default 1/86400: one change a day)")
    p.add_argument("--prior-time", type=float, default=60.0, help="prior strength, pseudo-seconds (default 60)")
    p.add_argument("--learn-observation", action="store_true",
                   help="EM: also learn each cell's P(hit|occ), P(hit|free) (stored as hit_occupied, hit_free)")
    p.add_argument("--unobserved", type=float, default=None,
                   help="belief of never-observed cells (default: the static map's, else 0.5)")
    p.add_argument("--max-range", type=float, default=None, help="no-return threshold [m] (default: the laser's)")
    p.add_argument("--miss-range", type=float, default=0.0,
                   help="metres of misses a no-return beam gives (default 0: dropouts are not free space)")
    p.add_argument("--png", default=None, help="also draw the result (as 'dyngrid show') to this PNG")
    add_bag_arguments(p)
    p.set_defaults(func=run)
    return p


def _expand_logs(items):
    """Paths of the session logs; a directory with manifest.json stands for its sessions."""
    import json
    from pathlib import Path

    from dyngrid.errors import InputError
    from dyngrid.io.rosbag import is_rosbag

    out = []
    for it in items:
        p = Path(it)
        if p.is_dir() and not is_rosbag(p):
            man = p / "manifest.json"
            if not man.exists():
                raise InputError("a directory argument needs a manifest.json (or list the logs)", p)
            try:
                sessions = json.loads(man.read_text())["sessions"]
                out.extend(p / s["log"] for s in sessions)
            except (ValueError, KeyError, TypeError) as err:
                raise InputError(f"cannot read the session list: {err}", man, field="sessions") from None
        else:
            out.append(p)
    return out


def _manifest_resolution(path):
    """The grid resolution a simulated session's manifest.json (next to the log) asks for, or None."""
    import json

    man = path.parent / "manifest.json"
    if not man.exists():
        return None, None
    try:
        data = json.loads(man.read_text())
        names = {s.get("log") for s in data.get("sessions", [])}
        if path.name not in names:
            return None, None
        return float(data["resolution"]), man
    except (ValueError, KeyError, TypeError):
        return None, None


def run(args) -> int:
    import time
    from pathlib import Path

    import numpy as np

    from dyngrid.errors import InputError, OptionError
    from dyngrid.grid.traversal import GridGeometry
    from dyngrid.hmm.dynamic_grid import from_learn_result
    from dyngrid.hmm.learn import LearnOptions, learn_rates
    from dyngrid.hmm.observations import collect_observations
    from dyngrid.cli.bagopts import bag_topics
    from dyngrid.io.logs import read_log
    from dyngrid.io.mapserver import load_map

    opt = LearnOptions(method=args.method, h_o=args.h_o, h_f=args.h_f, prior_rate=args.prior_rate,
                       prior_time=args.prior_time, unobserved_occupancy=args.unobserved,
                       learn_observation=args.learn_observation)
    popt = None
    if args.model == "periodic":
        from dyngrid.hmm.periodic import PeriodicOptions

        popt = PeriodicOptions(components=3 if args.components is None else args.components,
                               min_cycles=1.0 if args.min_cycles is None else args.min_cycles, h_o=args.h_o,
                               h_f=args.h_f)
    elif args.components is not None or args.min_cycles is not None:
        raise OptionError("--components and --min-cycles belong to the periodic model: add --model periodic")
    from dyngrid.cli.options import real
    from dyngrid.io.mapserver import map_inputs
    from dyngrid.io.outputs import NPZ, PNG, Output, check_outputs

    real(args.max_range, "--max-range", 0.0, open_lo=True)
    real(args.miss_range, "--miss-range", 0.0)
    paths = _expand_logs(args.logs)
    check_outputs([Output("--out", args.out, NPZ), Output("--png", args.png, PNG)],
                  [*map_inputs("--map", args.map), *((f"LOG {p}", p) for p in paths),
                   *((f"LOG {a}", a) for a in args.logs)])
    static = load_map(args.map)
    geom = GridGeometry.of(static)
    if popt is not None:
        from dyngrid.limits import MAX_ARRAY_BYTES

        if geom.num_cells * popt.components * 4 > MAX_ARRAY_BYTES:
            raise OptionError(f"--components {popt.components} on {geom.num_cells:,} cells makes arrays of "
                              f"{geom.num_cells * popt.components * 4:,} bytes, more than dyngrid reads back "
                              f"({MAX_ARRAY_BYTES:,}, dyngrid.limits.MAX_ARRAY_BYTES); use fewer components")
    keep, used_excl = [], set()
    for p in paths:
        hit = [e for e in args.exclude
               if Path(e).resolve() == p.resolve() or e in (p.name, p.stem, p.stem.split(".")[0])]
        if hit:
            used_excl.update(hit)
        else:
            keep.append(p)
    unused = [e for e in args.exclude if e not in used_excl]
    if unused:
        raise OptionError(f"--exclude {unused[0]} matches none of the logs")
    if not keep:
        raise OptionError("every log was excluded; nothing to learn from")
    for p in keep:
        res, man = _manifest_resolution(p)
        if res is not None and abs(res - static.resolution) > 1e-9:
            raise InputError(f"the map's resolution is {static.resolution:g} m but the sessions' grid ({man}) "
                             f"is {res:g} m; learn on a map of that resolution", args.map, field="resolution")
    t0 = time.perf_counter()
    topics = bag_topics(args, keep)
    logs = [read_log(p, topics=topics) for p in keep]
    t1 = time.perf_counter()
    # every pose must lie on the map: a map of another place or frame would learn garbage
    from dyngrid.hmm.observations import corrected_poses

    for log in logs:
        lp, _ = corrected_poses(log, args.poses)
        ok = np.isfinite(lp).all(axis=1)
        ix, iy = static.world_to_cell(lp[ok, :2])
        inside = static.in_bounds(ix, iy)
        if ok.any() and inside.mean() < 0.99:
            raise InputError(f"{100 * (1 - inside.mean()):.0f} % of the poses lie outside the map "
                             f"{args.map} (another place, or another frame?)", log.source, field="pose")
    obs = collect_observations(logs, geom, poses=args.poses, max_range=args.max_range, miss_range=args.miss_range)
    t2 = time.perf_counter()
    result = learn_rates(obs, opt, prior_occupancy=static.prob)
    t3 = time.perf_counter()
    periodic = None
    if popt is not None:
        from dyngrid.hmm.periodic import learn_periodic

        prior = static.prob if args.unobserved is None else np.full(static.shape, float(args.unobserved))
        periodic = learn_periodic(obs, popt, prior_occupancy=prior)
    t4 = time.perf_counter()
    dg = from_learn_result(result, geom, opt, origin=static.origin, periodic=periodic)
    dg.save(args.out)
    if args.png:
        from dyngrid.hmm.plot import show_dynamic

        show_dynamic(args.out, args.png)
    seen = result.observed > 0
    dyn = int(dg.dynamic_mask().sum())
    iters = result.iterations[seen]
    it_txt = f", EM iterations median {int(np.median(iters))} max {int(iters.max())}" if args.method == "em" else ""
    print(f"{args.out}: {len(logs)} sessions, {sum(len(g) for g in logs)} scans, {obs.num_records} records, "
          f"{int(seen.sum())} of {geom.num_cells} cells observed, {dyn} dynamic{it_txt}; read {t1 - t0:.1f} s, "
          f"traced {t2 - t1:.1f} s, learned ({args.method}) {t3 - t2:.1f} s")
    bpc = dg.bytes_per_cell()
    if periodic is None:
        print(f"model hmm: {bpc['hmm']:.0f} bytes/cell (entry rate, exit rate, belief at the end: float64)")
    else:
        used = periodic.used_components()[seen.reshape(periodic.shape)]
        hist = ", ".join(f"{k}: {int((used == k).sum())}" for k in range(periodic.components + 1))
        print(f"model periodic: {bpc['periodic']:.0f} bytes/cell (p0 and {periodic.components} components of "
              f"amplitude, phase, period), with the HMM rates {bpc['periodic'] + bpc['hmm']:.0f} bytes/cell; "
              f"observed cells by components used: {hist}; fitted {t4 - t3:.1f} s")
    return 0

"""``dyngrid sessions concat LOG... --out LOG``: join session logs into one continuous run."""

from __future__ import annotations


def add_parser(subparsers):
    p = subparsers.add_parser("sessions", help="work with session logs (concat)",
                              description="Operations on the session logs of a place.")
    sub = p.add_subparsers(dest="op", metavar="OP")
    c = sub.add_parser("concat", help="join logs into one continuous run",
                       description="Join CARMEN logs in the given order: each log's odometry is moved so it "
                                   "starts where the previous one ended, its timestamps shifted so time keeps "
                                   "increasing; TRUEPOS stays in the world frame.")
    c.add_argument("logs", nargs="+", help="CARMEN logs in order (a simulator directory's manifest.json "
                                           "stands for all its session logs)")
    c.add_argument("--out", required=True, help="output log (.gz/.bz2 to compress)")
    c.add_argument("--align", choices=("odometry", "truepos"), default="odometry",
                   help="odometry: each log starts where the previous one's odometry ended (default); "
                        "truepos: keep the true relative motion across each junction (from TRUEPOS), "
                        "as the paper's manually aligned run for SLAM (Sec. 6.1)")
    c.set_defaults(func=run)
    p.set_defaults(func=lambda args: (p.print_help(), 2)[1])
    return p


def run(args) -> int:
    import json
    from pathlib import Path

    from dyngrid.errors import InputError
    from dyngrid.sim.concat import concat_logs

    logs = []
    for a in args.logs:
        p = Path(a)
        if p.name == "manifest.json" or p.is_dir():
            man = p / "manifest.json" if p.is_dir() else p
            try:
                m = json.loads(man.read_text())
                logs += [man.parent / s["log"] for s in m["sessions"]]
            except (json.JSONDecodeError, KeyError, TypeError) as err:
                raise InputError(f"not a dyngrid simulator manifest ({err})", man) from None
        else:
            logs.append(p)
    from dyngrid.io.outputs import CARMEN, Output, check_outputs

    check_outputs([Output("--out", args.out, CARMEN)], [*(("LOG", a) for a in args.logs),
                                                        *((f"LOG {p}", p) for p in logs)])
    info = concat_logs(logs, args.out, align=args.align)
    print(f"{len(logs)} logs joined into {info['out']}")
    return 0

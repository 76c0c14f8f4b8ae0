"""``dyngrid evaluate TRAJ --relations REL [--reference REF [--align]] [--json]``: score a TUM trajectory."""

from __future__ import annotations


def add_parser(subparsers):
    p = subparsers.add_parser(
        "evaluate", help="relative-pose error (Kümmerle et al. 2009) and ATE of a TUM trajectory",
        description="Score a trajectory (TUM format: t x y z qx qy qz qw) with the relation metric of "
                    "Kümmerle et al. 2009 (--relations) and/or the ATE against --reference (another TUM file): "
                    "the poses as they are, or with --align after the SE(2) least-squares alignment of the "
                    "estimate onto the reference (Umeyama 1991 without scale, as evo's --align), for a reference "
                    "recorded in another fixed frame (a SLAM trajectory, a motion-capture frame).")
    p.add_argument("traj", help="estimated trajectory, TUM format")
    p.add_argument("--relations", help="relation file 't1 t2 x y z roll pitch yaw'")
    p.add_argument("--reference", help="reference trajectory (TUM) for ATE")
    p.add_argument("--align", action="store_true",
                   help="align the estimate onto the reference first (rotation and translation, no scale) and "
                        "report the alignment dx, dy [m], dyaw [rad]")
    p.add_argument("--tol", type=float, default=1e-3,
                   help="timestamp matching tolerance [s] (default 0.001)")
    p.add_argument("--json", action="store_true", help="print the results as JSON")
    p.set_defaults(func=run)
    return p


def run(args) -> int:
    import json

    from dyngrid.errors import OptionError
    from dyngrid.io.tum import read_tum

    from dyngrid.cli.options import real

    real(args.tol, "--tol", 0.0)
    if not args.relations and not args.reference:
        raise OptionError("give --relations REL and/or --reference REF")
    t, poses = read_tum(args.traj)
    out = {"trajectory": args.traj, "n_poses": int(len(t))}
    lines = []
    if args.relations:
        from dyngrid.io.relations import read_relations
        from dyngrid.metrics.relations import relation_error

        res = relation_error(t, poses, read_relations(args.relations), tol=args.tol)
        out["relations"] = res.as_dict()
        lines.append(res.summary())
    if args.reference:
        from dyngrid.metrics.ate import ate

        rt, rp = read_tum(args.reference)
        res = ate(t, poses, rt, rp, tol=max(args.tol, 1e-3), align=args.align)
        out["ate"] = dict(res.as_dict(), aligned=bool(args.align))
        lines.append(res.summary())
        if args.align:
            import math

            dx, dy, dyaw = res.alignment
            out["alignment"] = {"dx": dx, "dy": dy, "dyaw": dyaw, "dyaw_deg": math.degrees(dyaw)}
            lines.append(f"alignment (estimate onto reference): dx {dx:.4f} m, dy {dy:.4f} m, dyaw {dyaw:.6f} rad "
                         f"({math.degrees(dyaw):.3f} deg)")
        else:
            lines[-1] += " | unaligned (--align for a reference in another frame)"
    print(json.dumps(out, indent=2) if args.json else "\n".join(lines))
    return 0

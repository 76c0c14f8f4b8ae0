"""Join CARMEN logs into one continuous run (for an "all sessions as one run" static map and for SLAM).

As in the paper (§6.1: "the final and starting pose of the robot were manually aligned to preserve
continuity") and the benchmarking talk ("generate arbitrarily long datasets by combining real data"): log
``k + 1`` is moved so that its first odometry pose equals the last odometry pose of log ``k`` (the rigid
transform ``T = last_k ⊕ first_{k+1}⁻¹`` applied to every ODOM pose and to the FLASER ``x y theta`` and
``odom_*`` fields), and its timestamps are shifted so that its first message comes one scan interval after
the last message of log ``k``.  TRUEPOS poses stay in the world frame; their ``odom_*`` fields move with the
odometry.  PARAM lines are kept from the first log; a later log whose laser PARAMs differ is an error.

``align="truepos"`` keeps the *true* relative motion across each junction instead: log ``k + 1``'s first
odometry pose is put at ``last_k ⊕ (true_last_k⁻¹ ⊕ true_first_{k+1})`` (the relative pose between where the
robot stopped and where it started again, from the logs' TRUEPOS lines).  Sessions rarely end where the next
one starts; with plain odometry alignment SLAM sees a kidnapping at every such junction, while the paper's
manual alignment gave it a continuous path.  This is the alignment an operator would type in, taken from the
ground truth, so the SLAM comparison (§6.1) sees the same continuity.
"""

from __future__ import annotations

from pathlib import Path
from typing import NamedTuple

import numpy as np

from dyngrid.errors import InputError
from dyngrid.geometry import inverse, ominus, oplus

_LASER_PARAMS = ("robot_frontlaser_offset", "robot_front_laser_max")


class _Summary(NamedTuple):
    first: np.ndarray         # first odometry pose
    last: np.ndarray          # last odometry pose
    t_first: float
    t_last: float
    dt: float                 # median scan interval [s]
    params: dict
    true_first: np.ndarray | None  # first / last TRUEPOS pose (None without TRUEPOS lines)
    true_last: np.ndarray | None


def _scan_summary(path) -> _Summary:
    """First and last odometry pose, first and last timestamp, median scan interval, params, first and last
    TRUEPOS pose of a log."""
    from dyngrid.io.carmen import Laser, Odom, Param, TruePos, iter_records

    first = last = None
    true_first = true_last = None
    t_first = t_last = None
    laser_t = []
    params = {}
    for rec in iter_records(path):
        if isinstance(rec, Param):
            params.setdefault(rec.name, rec.value)
            continue
        if isinstance(rec, (Odom, Laser, TruePos)):
            t_first = rec.timestamp if t_first is None else t_first
            t_last = rec.timestamp
        if isinstance(rec, TruePos):
            true_first = rec.pose if true_first is None else true_first
            true_last = rec.pose
        if isinstance(rec, (Odom, Laser)):
            p = rec.pose if isinstance(rec, Odom) else rec.odom
            first = p if first is None else first
            last = p
        if isinstance(rec, Laser):
            if rec.kind == "ROBOTLASER1":
                raise InputError("ROBOTLASER1 logs cannot be concatenated (only FLASER/RLASER/ODOM/TRUEPOS)",
                                 path, rec.line)
            laser_t.append(rec.timestamp)
    if first is None:
        raise InputError("no ODOM or laser messages", path)
    dt = float(np.median(np.diff(laser_t))) if len(laser_t) > 1 else 0.1
    tf = None if true_first is None else np.array(true_first)
    tl = None if true_last is None else np.array(true_last)
    return _Summary(np.array(first), np.array(last), t_first, t_last, max(dt, 1e-3), params, tf, tl)


def concat_logs(paths, out, hostname: str = "dyngrid", align: str = "odometry") -> dict:
    """Concatenate CARMEN ``paths`` into ``out``; return a summary (per-log transform and time shift).

    Parameters
    ----------
    paths : list of str or Path
        Two or more logs, in order.
    out : str or Path
        Output log (``.gz`` / ``.bz2`` compress).
    align : {"odometry", "truepos"}
        Continuity of the odometry (default) or of the true relative motion across each junction (needs
        TRUEPOS lines in every log); see the module docstring.
    """
    from dyngrid.io.carmen import CarmenWriter, Comment, Laser, Odom, Param, TruePos, iter_records

    if align not in ("odometry", "truepos"):
        raise InputError(f"align must be 'odometry' or 'truepos', got {align!r}", field="align")
    paths = [Path(p) for p in paths]
    if len(paths) < 1:
        raise InputError("give at least one log to concatenate")
    out = Path(out)
    if any(out.resolve() == p.resolve() for p in paths):
        raise InputError("the output would overwrite an input log", out)
    summaries = [_scan_summary(p) for p in paths]
    p0 = summaries[0].params
    if align == "truepos":
        for p, s in zip(paths, summaries):
            if s.true_first is None:
                raise InputError("align='truepos' needs TRUEPOS lines in every log; this one has none", p,
                                 field="TRUEPOS")
    for p, s in zip(paths[1:], summaries[1:]):
        for k in _LASER_PARAMS:
            if k in p0 and k in s.params and s.params[k] != p0[k]:
                raise InputError(f"PARAM {k} is {s.params[k]} here but {p0[k]} in {paths[0]}", p, field=k)
    transforms, shifts = [], []
    prev_last_pose = None
    prev_last_t = None
    prev_dt = None
    prev_true_last = None
    for first, last, t_first, t_last, dt, _, true_first, true_last in summaries:
        if prev_last_pose is None:
            T = np.zeros(3)
            shift = 0.0
        else:
            target = prev_last_pose
            if align == "truepos":
                target = oplus(prev_last_pose, ominus(prev_true_last, true_first))
            T = oplus(target, inverse(first))
            shift = (prev_last_t + prev_dt) - t_first
        transforms.append(T)
        shifts.append(shift)
        prev_last_pose = oplus(T, last)
        prev_last_t = t_last + shift
        prev_dt = dt
        prev_true_last = true_last

    with CarmenWriter(out, hostname=hostname, t0=None) as w:
        w.header()
        w.comment("concatenated by dyngrid sessions concat: " + " ".join(p.name for p in paths))
        for k, p in enumerate(paths):
            T, shift = transforms[k], shifts[k]
            w.comment(f"--- {p.name}: odometry moved by {np.round(T, 6).tolist()}, time shifted by "
                      f"{shift:.6f} s")
            for rec in iter_records(p):
                if isinstance(rec, Param):
                    if k == 0:
                        w.param(rec.name, rec.value, 0.0)
                elif isinstance(rec, Comment):
                    continue
                elif isinstance(rec, Odom):
                    w.odom(oplus(T, np.array(rec.pose)), rec.tv, rec.rv, rec.timestamp + shift, rec.accel)
                elif isinstance(rec, Laser):
                    w.flaser(rec.ranges, oplus(T, np.array(rec.pose)), oplus(T, np.array(rec.odom)),
                             rec.timestamp + shift, kind=rec.kind)
                elif isinstance(rec, TruePos):
                    w.truepos(rec.pose, oplus(T, np.array(rec.odom)), rec.timestamp + shift)
    return {"logs": [str(p) for p in paths], "align": align, "transforms": [np.round(T, 9).tolist() for T in transforms],
            "time_shifts": shifts, "out": str(out)}

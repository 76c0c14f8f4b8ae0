"""Log variants for testing SLAM away from the logs it was tuned on (deterministic, seeded).

Each variant is made from a raw CARMEN log and its relations file (Kümmerle et al. 2009) and keeps the
scans' timestamps, so the original relations still score it:

``beams361``
    every scan resampled to 361 beams over 180° (0.5° apart, CARMEN's odd-count layout): linear
    interpolation between the two nearest source beams where both return and agree within
    ``_BLEND_GAP`` m, else the nearest beam; bearings more than one source step outside the source fan get
    no return.
``laserodom``
    361 beams written as ROBOTLASER1 records without any ODOM record: the odometry is only the robot pose
    inside the laser messages (the layout of CARMEN logs written by the ROBOTLASER1 logger).
``reversals``
    the odometry corrupted in stretches: translation reversed (the odometry says backward while the robot
    drives forward), heading noise added, and single-step jumps of ``jump`` m; the ranges are untouched.
``loopcut``
    the log cut right after the scan where the first long loop closes (the first relation whose two stamps
    lie at least ``loop_gap`` s apart); the relations are kept where both stamps remain.
``sparse``
    about 2,000 scans (every scan a relation names, and every k-th of the rest), 361 beams over 180°, written
    as FLASER records without any ODOM record: few scans far apart, the odometry only in the laser messages.
``fan360``
    361 beams 1° apart over 360° (the source's 180° in front, no return behind), written as FLASER without
    ODOM records: the file says only "361 beams", which CARMEN's convention reads as 0.5° over 180°.

:func:`make_variant` returns the variant as a :class:`~dyngrid.io.scanlog.ScanLog` with its relations;
:func:`write_variant` writes ``NAME.log`` and ``NAME.relations`` for ``dyngrid slam`` / ``dyngrid evaluate``.
"""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path

import numpy as np

from dyngrid.errors import InputError
from dyngrid.geometry import ominus, oplus, wrap_angle
from dyngrid.io.carmen import flaser_angles, write_scanlog
from dyngrid.io.relations import Relations, seconds_to_us, write_relations
from dyngrid.io.scanlog import LaserConfig, ScanLog

VARIANTS = ("beams361", "laserodom", "reversals", "loopcut", "sparse", "fan360")
SPARSE_SCANS = 2000
_BLEND_GAP = 0.2  # [m] neighbouring readings closer than this are interpolated, else the nearest is kept


def resample_beams(log: ScanLog, n: int = 361) -> ScanLog:
    """The log with every scan resampled to ``n`` beams over CARMEN's 180° fan (see module docstring)."""
    if n < 2:
        raise ValueError(f"need at least 2 beams, got {n}")
    src = log.laser.angles
    amin, inc = flaser_angles(n)
    dst = amin + inc * np.arange(n)
    step = float(log.laser.angle_increment)
    f = (dst - src[0]) / step
    lo = np.clip(np.floor(f).astype(np.int64), 0, src.size - 1)
    hi = np.clip(lo + 1, 0, src.size - 1)
    w = np.clip(f - lo, 0.0, 1.0)
    r_lo, r_hi = log.ranges[:, lo], log.ranges[:, hi]
    maxr = log.laser.max_range
    near = np.where(w[None, :] < 0.5, r_lo, r_hi)
    ok = (r_lo < maxr) & (r_hi < maxr) & (np.abs(r_lo - r_hi) <= _BLEND_GAP)
    out = np.where(ok, (1.0 - w)[None, :] * r_lo + w[None, :] * r_hi, near)
    outside = (f < -1.0) | (f > src.size)
    out[:, outside] = maxr
    laser = LaserConfig(num_beams=n, angle_min=float(amin), angle_increment=float(inc), max_range=maxr,
                        offset=log.laser.offset)
    return replace(log, ranges=np.ascontiguousarray(out), laser=laser)


def corrupt_odometry(log: ScanLog, seed: int = 0, *, stretches: int = 12, stretch_s: float = 1.5,
                     heading_sigma: float = 0.03, jumps: int = 5, jump: float = 0.4) -> ScanLog:
    """The log with odometry reversals, heading noise and jumps in seeded random stretches.

    ``stretches`` stretches of ``stretch_s`` seconds each have their translation increments reversed and
    ``heading_sigma`` [rad per scan] of heading noise added; ``jumps`` single scans get an extra ``jump`` [m]
    in a random direction.  The increments elsewhere are the log's own.
    """
    rng = np.random.default_rng(seed)
    n = len(log)
    u = ominus(log.odom[:-1], log.odom[1:])  # increment k: scan k in the frame of scan k-1 (k = 1..n-1)
    dt = float(np.median(np.diff(log.timestamps)))
    length = max(2, int(round(stretch_s / max(dt, 1e-3))))
    starts = np.sort(rng.choice(np.arange(1, n - length - 1), size=stretches, replace=False))
    for s in starts:
        sl = slice(s, s + length)
        u[sl, :2] = -u[sl, :2]
        u[sl, 2] = u[sl, 2] + rng.normal(0.0, heading_sigma, size=length)
    for k in rng.choice(np.arange(1, n - 1), size=jumps, replace=False):
        a = rng.uniform(-np.pi, np.pi)
        u[k, 0] += jump * np.cos(a)
        u[k, 1] += jump * np.sin(a)
    odo = np.empty_like(log.odom)
    odo[0] = log.odom[0]
    for k in range(1, n):
        odo[k] = oplus(odo[k - 1], u[k - 1])
    odo[:, 2] = wrap_angle(odo[:, 2])
    return replace(log, odom=odo, pose=odo.copy())


def first_loop_stamp(relations: Relations, loop_gap: float = 60.0) -> int:
    """Stamp [µs] of the later end of the first relation spanning at least ``loop_gap`` seconds."""
    gap = (relations.t2_us - relations.t1_us).astype(np.float64) * 1e-6
    late = np.maximum(relations.t1_us, relations.t2_us)
    idx = np.nonzero(np.abs(gap) >= loop_gap)[0]
    if idx.size == 0:
        raise InputError(f"no relation spans {loop_gap} s: no loop to cut at", relations.source, field="t1/t2")
    return int(late[idx].min())


def cut_at_loop(log: ScanLog, relations: Relations, loop_gap: float = 60.0) -> tuple[ScanLog, Relations]:
    """The log up to the scan where the first long loop closes, and the relations inside it."""
    t_cut = first_loop_stamp(relations, loop_gap)
    ts = seconds_to_us(log.timestamps)
    keep = int(np.searchsorted(ts, t_cut + 1000, side="right"))
    return log.subset(slice(0, keep)), restrict_relations(relations, ts[:keep])


def restrict_relations(relations: Relations, stamps_us: np.ndarray, tol_us: int = 1000) -> Relations:
    """The relations whose two stamps both lie within ``tol_us`` of one of ``stamps_us``."""
    s = np.sort(np.asarray(stamps_us, dtype=np.int64))

    def present(q):
        pos = np.clip(np.searchsorted(s, q), 1, len(s) - 1)
        return np.minimum(np.abs(s[pos] - q), np.abs(s[pos - 1] - q)) <= tol_us

    m = present(relations.t1_us) & present(relations.t2_us)
    idx = np.nonzero(m)[0]
    return Relations(t1=[relations.t1[i] for i in idx], t2=[relations.t2[i] for i in idx],
                     t1_us=relations.t1_us[idx], t2_us=relations.t2_us[idx], delta=relations.delta[idx],
                     source=relations.source)


def thin_scans(log: ScanLog, relations: Relations, target: int = SPARSE_SCANS, tol_us: int = 1000):
    """Indices of the scans kept by ``sparse``: every scan within ``tol_us`` of a relation's stamp, and every
    k-th scan with k chosen so that about ``target`` scans remain."""
    ts = seconds_to_us(log.timestamps)
    stamps = np.unique(np.concatenate([relations.t1_us, relations.t2_us]))
    pos = np.clip(np.searchsorted(ts, stamps), 1, len(ts) - 1)
    near = np.where(np.abs(ts[pos] - stamps) < np.abs(ts[pos - 1] - stamps), pos, pos - 1)
    keep = np.zeros(len(ts), dtype=bool)
    keep[near[np.abs(ts[near] - stamps) <= tol_us]] = True
    rest = target - int(keep.sum())
    if rest > 0:
        keep[:: max(1, len(ts) // rest)] = True
    return np.nonzero(keep)[0]


def fan_360(log: ScanLog, n: int = 361) -> ScanLog:
    """The log as an ``n``-beam laser over 360° (odd ``n``: first and last beam both point backwards): each
    bearing within the source's fan takes the nearest source beam, the others get no return."""
    amin, inc = -np.pi, 2 * np.pi / (n - 1 if n % 2 else n)
    dst = amin + inc * np.arange(n)
    src = log.laser.angles
    step = float(log.laser.angle_increment)
    f = (dst - src[0]) / step
    idx = np.clip(np.round(f).astype(np.int64), 0, src.size - 1)
    out = log.ranges[:, idx].copy()
    out[:, (f < -0.5) | (f > src.size - 0.5)] = log.laser.max_range
    laser = LaserConfig(num_beams=n, angle_min=float(amin), angle_increment=float(inc),
                        max_range=log.laser.max_range, offset=log.laser.offset)
    return replace(log, ranges=np.ascontiguousarray(out), laser=laser)


def make_variant(name: str, log: ScanLog, relations: Relations, seed: int = 0) -> tuple[ScanLog, Relations]:
    """Variant ``name`` (one of :data:`VARIANTS`) of a raw log; the robot pose is set to the odometry."""
    base = replace(log, pose=log.odom.copy(), true_pose=None)
    if name == "beams361":
        return resample_beams(base, 361), relations
    if name == "laserodom":
        return resample_beams(base, 361), relations
    if name == "reversals":
        return corrupt_odometry(base, seed), relations
    if name == "loopcut":
        return cut_at_loop(base, relations)
    if name == "sparse":
        v = resample_beams(base, 361).subset(thin_scans(base, relations))
        return v, restrict_relations(relations, seconds_to_us(v.timestamps))
    if name == "fan360":
        return fan_360(base, 361), relations
    raise ValueError(f"unknown variant {name!r}; valid: {', '.join(VARIANTS)}")


def write_variant(name: str, log: ScanLog, relations: Relations, out_dir, stem: str, seed: int = 0):
    """Write variant ``name`` as ``out_dir/STEM-NAME.log`` and ``.relations``; returns both paths."""
    v, rel = make_variant(name, log, relations, seed)
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    lp, rp = out / f"{stem}-{name}.log", out / f"{stem}-{name}.relations"
    if name == "laserodom":
        write_scanlog(lp, v, odom=False, truepos=False, kind="ROBOTLASER1")
    elif name in ("sparse", "fan360"):
        # FLASER carries only the ranges: the file does not say how the beams are laid out
        amin, inc = flaser_angles(v.laser.num_beams)
        flat = replace(v, laser=replace(v.laser, angle_min=float(amin), angle_increment=float(inc)))
        write_scanlog(lp, flat, odom=False, truepos=False, kind="FLASER")
    else:
        write_scanlog(lp, v, odom=True, truepos=False, kind="FLASER")
    write_relations(rp, rel.t1, rel.t2, rel.delta)
    return lp, rp

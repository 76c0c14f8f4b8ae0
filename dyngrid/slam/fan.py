"""The laser's field of view from the data.

A CARMEN FLASER record carries only the beam count: the reader lays ``n`` beams over 180° (CARMEN's
convention for SICK scanners).  A 361-beam scan may as well be 1° over 360°.  :func:`fan_check` tests
candidate fans against the log itself: pairs of scans between which the odometry turned 0.2 to 0.6 rad are
matched scan to scan with the rotation held at the odometry's turn (± ``turn_tol``) and the translation free.
Under the right fan the turn lines the two scans up; under a wrong one the bearings are scaled, the turn
does not, and the match scores lower.  :func:`resolve_fan` picks the fan for SLAM: ``--fov`` if given, else
the log's ``PARAM laser_front_laser_fov`` / ``laser_front_laser_resolution``, else the data's when it scores
``margin`` higher than the reader's layout, else the reader's.  A log that states its angles (ROBOTLASER1,
a bag's LaserScan) keeps them unless ``--fov`` is given.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

import numpy as np

from dyngrid.errors import InputError, OptionError
from dyngrid.geometry import ominus
from dyngrid.io.carmen import flaser_angles
from dyngrid.io.scanlog import LaserConfig, ScanLog
from dyngrid.slam.scanmatch import local_map_table, match, scan_points

CANDIDATE_FOVS = (180.0, 360.0, 270.0, 240.0)  # [deg] SICK LMS, 360° scanners, Hokuyo UTM, Hokuyo URG


def fan_layout(n: int, fov_deg: float) -> tuple[float, float]:
    """``(angle_min, angle_increment)`` [rad] of ``n`` beams centred on the laser's axis over ``fov_deg``.

    180°: CARMEN's FLASER layout (:func:`dyngrid.io.carmen.flaser_angles`).  360°: the first and the last of
    an odd count point the same way (``360/(n−1)`` apart), an even count closes the circle (``360/n``).
    Others: ``fov/(n−1)`` apart, from ``−fov/2``."""
    if n < 2:
        raise ValueError(f"need at least 2 beams, got {n}")
    if not 0.0 < fov_deg <= 360.0:
        raise ValueError(f"field of view must be in (0, 360] degrees, got {fov_deg}")
    if abs(fov_deg - 180.0) < 1e-9:
        return flaser_angles(n)
    fov = math.radians(fov_deg)
    if abs(fov_deg - 360.0) < 1e-9:
        inc = fov / (n - 1) if n % 2 == 1 else fov / n
        return -math.pi, inc
    return -fov / 2.0, fov / (n - 1)


def with_fan(log: ScanLog, fov_deg: float) -> ScanLog:
    """The log with its beams laid out over ``fov_deg`` (:func:`fan_layout`)."""
    amin, inc = fan_layout(log.laser.num_beams, fov_deg)
    las = log.laser
    return replace(log, laser=LaserConfig(num_beams=las.num_beams, angle_min=float(amin), angle_increment=float(inc),
                                          max_range=las.max_range, offset=las.offset))


def fov_of(laser: LaserConfig) -> float:
    """Field of view [deg] a layout spans (first to last beam, plus one step for the closed even layouts)."""
    span = laser.angle_increment * (laser.num_beams - 1)
    if laser.num_beams % 2 == 0 and abs(laser.angle_min + math.pi / 2) < 1e-6 and abs(
            laser.angle_increment * laser.num_beams - math.pi) < 1e-6:
        span = math.pi  # CARMEN's even FLASER layout
    if abs(laser.angle_min + math.pi) < 1e-6 and abs(laser.angle_increment * laser.num_beams - 2 * math.pi) < 1e-6:
        span = 2 * math.pi
    return math.degrees(span)


@dataclass(frozen=True)
class FanCheck:
    """scores: ``{fov_deg: median match score}`` over ``pairs`` turning scan pairs; ``best``: the top one."""

    scores: dict
    pairs: int
    best: float | None


def _turn_pairs(odo: np.ndarray, lo: float = 0.2, hi: float = 0.6, max_move: float = 1.0, count: int = 60):
    """Scan pairs (a, b): b is the first scan after a with the odometry turned at least ``lo`` rad, kept when the
    turn stays below ``hi`` and the translation below ``max_move`` m; ``count`` pairs spread over the log."""
    n = len(odo)
    out = []
    a = 0
    while a < n - 1:
        b = a + 1
        turn = 0.0
        while b < n:
            turn = abs(float(ominus(odo[a], odo[b])[2]))
            if turn >= lo:
                break
            b += 1
        if b >= n:
            break
        u = ominus(odo[a], odo[b])
        if turn < hi and math.hypot(u[0], u[1]) < max_move:
            out.append((a, b))
        a = b
    if len(out) > count:
        idx = np.linspace(0, len(out) - 1, count).round().astype(int)
        out = [out[i] for i in np.unique(idx)]
    return out


def fan_check(log: ScanLog, fovs=CANDIDATE_FOVS, *, count: int = 60, turn_tol: float = 0.03,
              window: float = 0.3, resolution: float = 0.05, sigma: float = 0.05,
              use_range: float = 15.0) -> FanCheck:
    """Median scan-to-scan match score of each candidate fan over turning scan pairs (module docstring)."""
    odo = log.laser_poses("odom")
    pairs = _turn_pairs(odo, count=count)
    if len(pairs) < 5:
        return FanCheck(scores={}, pairs=len(pairs), best=None)
    scores = {}
    for fov in fovs:
        las = with_fan(log, fov).laser
        ang = las.angles
        s = []
        for a, b in pairs:
            pa = scan_points(log.ranges[a], ang, las.max_range, use_range=use_range)
            pb = scan_points(log.ranges[b], ang, las.max_range, use_range=use_range)
            if len(pa) < 20 or len(pb) < 20:
                continue
            tab = local_map_table([np.zeros(3)], [pa], resolution, sigma)
            s.append(match(tab, pb, ominus(odo[a], odo[b]), window=(window, window, turn_tol)).score)
        scores[float(fov)] = float(np.median(s)) if s else 0.0
    best = max(scores, key=scores.get) if scores else None
    return FanCheck(scores=scores, pairs=len(pairs), best=best)


def _param_fov(log: ScanLog) -> float | None:
    """Field of view [deg] the log's CARMEN PARAMs state (``laser_front_laser_fov``, else
    ``laser_front_laser_resolution`` × the beam steps), or None."""
    p = log.params or {}
    n = log.laser.num_beams
    for name in ("laser_front_laser_fov", "laser_front_laser_resolution"):
        if name not in p:
            continue
        try:
            v = float(p[name])
        except ValueError:
            raise InputError(f"PARAM {name} is not a number: {p[name]!r}", log.source, field=name) from None
        if name.endswith("_resolution"):
            if not v > 0:
                raise InputError(f"PARAM {name} must be positive, got {p[name]!r}", log.source, field=name)
            v = v * (n - 1 if n % 2 == 1 else n)
        if not 0.0 < v <= 360.0:
            raise InputError(f"PARAM {name} gives a field of view of {v:g}°, not in (0, 360]", log.source,
                             field=name)
        return v
    return None


def resolve_fan(log: ScanLog, fov: float | None = None, stated: bool = False, margin: float = 0.1):
    """The log with the fan SLAM should use, and a dict saying where it came from (``source``: "option",
    "PARAM", "data", "log"), the data's scores and any note to print (see module docstring)."""
    if fov is not None:
        if not (math.isfinite(fov) and 0.0 < fov <= 360.0):
            raise OptionError(f"--fov must be in (0, 360] degrees, got {fov:g}")
        return with_fan(log, fov), dict(source="option", fov_deg=float(fov), note=None)
    if stated:
        return log, dict(source="log", fov_deg=fov_of(log.laser), note=None)
    pf = _param_fov(log)
    if pf is not None:
        return with_fan(log, pf), dict(source="PARAM", fov_deg=float(pf), note=None)
    own = fov_of(log.laser)
    chk = fan_check(log)
    info = dict(source="log", fov_deg=own, scores={f"{k:g}": v for k, v in chk.scores.items()}, pairs=chk.pairs,
                note=None)
    if chk.best is None:
        return log, info
    mine = max((v for k, v in chk.scores.items() if abs(k - own) < 0.5), default=None)
    if mine is None:
        mine = chk.scores.get(180.0, 0.0)
    if abs(chk.best - own) >= 0.5 and chk.scores[chk.best] >= mine + margin:
        info.update(source="data", fov_deg=float(chk.best),
                    note=(f"the log does not state the laser's field of view; its {log.laser.num_beams} beams "
                          f"line up over {chk.best:g}° (match score {chk.scores[chk.best]:.2f}, against "
                          f"{mine:.2f} over {own:g}°, in {chk.pairs} turning scan pairs): using {chk.best:g}° "
                          f"(--fov sets it)"))
        return with_fan(log, chk.best), info
    return log, info


def states_angles(path, lenient: bool = False) -> bool:
    """True when the log's laser messages carry their own angles: a ROS bag (LaserScan) or a CARMEN log whose
    first laser message is ROBOTLASER1 (FLASER / RLASER carry only the beam count)."""
    from dyngrid.io.carmen import Laser, iter_records
    from dyngrid.io.rosbag import is_rosbag

    if is_rosbag(path):
        return True
    for rec in iter_records(path, lenient=lenient):
        if isinstance(rec, Laser):
            return rec.kind == "ROBOTLASER1"
    return False

"""CARMEN log files: a streaming reader and a writer.

Record layouts (one message per line, whitespace separated; ``#`` starts a comment line)::

    PARAM name value [ipc_hostname ipc_timestamp]
    ODOM x y theta tv rv accel ipc_timestamp ipc_hostname logger_timestamp
    FLASER n r_0 .. r_{n-1} x y theta odom_x odom_y odom_theta ipc_timestamp ipc_hostname logger_timestamp
    RLASER (as FLASER, rear laser)
    TRUEPOS true_x true_y true_theta odom_x odom_y odom_theta ipc_timestamp ipc_hostname logger_timestamp
    ROBOTLASER1 laser_type start_angle fov angular_res max_range accuracy remission_mode
                n r_0 .. r_{n-1} m e_0 .. e_{m-1}
                laser_x laser_y laser_theta robot_x robot_y robot_theta
                tv rv forward_safety_dist side_safety_dist turn_axis ipc_timestamp ipc_hostname logger_timestamp

FLASER/RLASER beams span 180°: beam ``i`` points at ``−90° + i·180°/n`` for even ``n`` (180, 360) and at
``−90° + i·180°/(n−1)`` for odd ``n`` (181, 361).  CARMEN writes the *laser* pose in ``x y theta`` (the robot
pose compounded with ``PARAM robot_frontlaser_offset``); logs corrected by SLAM tools often write the corrected
robot pose in both ``x y theta`` and ``odom_*``.  :func:`read_scanlog` returns robot poses: with
``pose_frame="auto"`` a message whose ``x y theta`` equals its ``odom_*`` is taken as a robot pose, any other as
the laser pose (the offset is removed).

Files ending in ``.gz`` or ``.bz2`` are read (and written) transparently.  Strict reading raises
:class:`~dyngrid.errors.InputError` naming file, line and field; ``lenient=True`` skips bad lines and counts them.
"""

from __future__ import annotations

import bz2
import gzip
import io
import math
from dataclasses import dataclass
from pathlib import Path
from typing import Iterator

import numpy as np

from dyngrid.errors import InputError
from dyngrid.geometry import ominus, oplus, wrap_angle
from dyngrid.io.numbers import NUMBER as _NUMBER
from dyngrid.io.scanlog import LaserConfig, ScanLog
from dyngrid.limits import MAX_BEAMS

LASER_TYPES = ("FLASER", "RLASER", "ROBOTLASER1")
KNOWN_TYPES = LASER_TYPES + ("ODOM", "TRUEPOS", "PARAM", "SYNC", "NEFF")


# --------------------------------------------------------------------------------------------- records
@dataclass(frozen=True)
class Param:
    name: str
    value: str
    line: int


@dataclass(frozen=True)
class Odom:
    pose: tuple  # (x, y, theta) [m, m, rad]
    tv: float  # [m/s]
    rv: float  # [rad/s]
    accel: float
    timestamp: float  # ipc_timestamp [s]
    stamp: str  # ipc_timestamp as written
    logger_timestamp: float
    line: int


@dataclass(frozen=True)
class Laser:
    """A laser message (FLASER, RLASER or ROBOTLASER1)."""

    kind: str
    ranges: np.ndarray  # (n,) float64 [m]
    angle_min: float  # [rad], laser frame
    angle_increment: float  # [rad]
    max_range: float | None  # from the message (ROBOTLASER1) or None
    pose: tuple  # message x y theta (laser pose by CARMEN convention)
    odom: tuple  # robot odometry pose
    timestamp: float
    stamp: str
    logger_timestamp: float
    line: int
    laser_pose_in_message: tuple | None = None  # ROBOTLASER1 only: explicit laser pose


@dataclass(frozen=True)
class TruePos:
    pose: tuple
    odom: tuple
    timestamp: float
    stamp: str
    logger_timestamp: float
    line: int


@dataclass(frozen=True)
class Comment:
    text: str
    line: int


# --------------------------------------------------------------------------------------------- opening
def open_text(path: str | Path, mode: str = "rt"):
    """Open a possibly compressed text file (``.gz``, ``.bz2``) for reading or writing."""
    p = str(path)
    if p.endswith(".gz"):
        if "w" in mode:
            # mtime=0 and no file name in the header: the same content gives byte-identical files.
            raw = open(p, "wb")
            gz = gzip.GzipFile(filename="", mode="wb", fileobj=raw, mtime=0)
            return _ClosingTextWrapper(gz, raw)
        return gzip.open(p, mode, encoding="ascii", errors="replace")
    if p.endswith(".bz2"):
        return bz2.open(p, mode, encoding="ascii", errors="replace")
    return open(p, mode, encoding="ascii", errors="replace")


class _ClosingTextWrapper(io.TextIOWrapper):
    def __init__(self, gz, raw):
        super().__init__(gz, encoding="ascii")
        self._raw = raw

    def close(self):
        super().close()
        self._raw.close()


def flaser_angles(n: int) -> tuple[float, float]:
    """``(angle_min, angle_increment)`` [rad] of an ``n``-beam FLASER (180° field of view)."""
    inc = math.pi / n if n % 2 == 0 else math.pi / max(n - 1, 1)
    return -math.pi / 2.0, inc


# --------------------------------------------------------------------------------------------- parsing
class _Line:
    """Tokens of one line with checked numeric access."""

    __slots__ = ("tok", "path", "lineno", "kind")

    def __init__(self, tok, path, lineno):
        self.tok = tok
        self.path = path
        self.lineno = lineno
        self.kind = tok[0]

    def need(self, n, what):
        if len(self.tok) < n:
            raise InputError(f"truncated {self.kind} record: {len(self.tok)} fields, need at least {n} ({what})",
                             self.path, self.lineno, self.kind)

    def num(self, i, name):
        try:
            v = float(self.tok[i])
            if not _NUMBER.match(self.tok[i]) and math.isfinite(v):  # 1_0: float() takes it, CARMEN does not
                raise ValueError(self.tok[i])
        except (IndexError, ValueError):
            got = self.tok[i] if i < len(self.tok) else "nothing"
            raise InputError(f"expected a number, got {got!r}", self.path, self.lineno,
                             f"{self.kind} {name}") from None
        if not math.isfinite(v):
            raise InputError(f"not a finite number: {self.tok[i]!r}", self.path, self.lineno,
                             f"{self.kind} {name}")
        return v

    def int_(self, i, name, lo=0, hi=None):
        v = self.num(i, name)
        if v != int(v) or v < lo:
            want = "a non-negative integer" if lo == 0 else f"an integer >= {lo}"
            raise InputError(f"expected {want}, got {self.tok[i]!r}", self.path,
                             self.lineno, f"{self.kind} {name}")
        if hi is not None and v > hi:
            raise InputError(f"{int(v)} is more than dyngrid reads ({hi}, dyngrid.limits.MAX_BEAMS)",
                             self.path, self.lineno, f"{self.kind} {name}")
        return int(v)

    def pose(self, i, name):
        return (self.num(i, f"{name}_x"), self.num(i + 1, f"{name}_y"), self.num(i + 2, f"{name}_theta"))

    def stamps(self, i):
        """ipc_timestamp (value, string) and logger_timestamp starting at token ``i``."""
        self.need(i + 3, "ipc_timestamp ipc_hostname logger_timestamp")
        return self.num(i, "ipc_timestamp"), self.tok[i], self.num(i + 2, "logger_timestamp")

    def ranges(self, start, n):
        self.need(start + n, f"{n} range readings")
        try:
            if "_" in "".join(self.tok[start:start + n]):  # float() takes 1_0; CARMEN numbers have no "_"
                raise ValueError
            r = np.array(self.tok[start:start + n], dtype=np.float64)
        except ValueError:
            for j in range(n):
                self.num(start + j, f"range[{j}]")
            raise
        bad = ~np.isfinite(r) | (r < 0.0)
        if bad.any():
            j = int(np.argmax(bad))
            raise InputError(f"range must be finite and >= 0, got {self.tok[start + j]!r}", self.path,
                             self.lineno, f"{self.kind} range[{j}]")
        return r


def _parse(line: _Line):
    k = line.kind
    if k == "PARAM":
        line.need(3, "name value")
        return Param(line.tok[1], line.tok[2], line.lineno)
    if k == "ODOM":
        line.need(10, "x y theta tv rv accel ipc_timestamp ipc_hostname logger_timestamp")
        t, s, lt = line.stamps(7)
        return Odom(line.pose(1, "odom"), line.num(4, "tv"), line.num(5, "rv"), line.num(6, "accel"),
                    t, s, lt, line.lineno)
    if k in ("FLASER", "RLASER"):
        line.need(2, "num_readings")
        n = line.int_(1, "num_readings", lo=1, hi=MAX_BEAMS)
        line.need(2 + n + 9, f"{n} ranges, x y theta odom_x odom_y odom_theta and 3 stamp fields")
        r = line.ranges(2, n)
        i = 2 + n
        t, s, lt = line.stamps(i + 6)
        amin, inc = flaser_angles(n)
        if k == "RLASER":
            amin += math.pi
        return Laser(k, r, amin, inc, None, line.pose(i, "laser"), line.pose(i + 3, "odom"), t, s, lt,
                     line.lineno)
    if k == "ROBOTLASER1":
        line.need(9, "laser header and num_readings")
        start = line.num(2, "start_angle")
        fov = line.num(3, "field_of_view")
        res = line.num(4, "angular_resolution")
        maxr = line.num(5, "maximum_range")
        n = line.int_(8, "num_readings", lo=1, hi=MAX_BEAMS)
        if n > 1 and not res > 0:
            raise InputError(f"must be positive for {n} beams, got {line.tok[4]!r}", line.path, line.lineno,
                             "ROBOTLASER1 angular_resolution")
        if not maxr > 0:
            raise InputError(f"must be positive, got {line.tok[5]!r}", line.path, line.lineno,
                             "ROBOTLASER1 maximum_range")
        r = line.ranges(9, n)
        i = 9 + n
        line.need(i + 1, "num_remissions")
        m = line.int_(i, "num_remissions")
        i += 1 + m
        line.need(i + 11 + 3, "laser pose, robot pose, tv rv safety distances turn_axis and stamps")
        lp = line.pose(i, "laser")
        rp = line.pose(i + 3, "robot")
        t, s, lt = line.stamps(i + 11)
        if n > 1 and not (abs(res * (n - 1) - fov) < 1e-3 or abs(res * n - fov) < 1e-3):
            # Trust the resolution; fov is informative only.
            pass
        return Laser(k, r, start, res, maxr, rp, rp, t, s, lt, line.lineno, laser_pose_in_message=lp)
    if k == "TRUEPOS":
        line.need(10, "true_x true_y true_theta odom_x odom_y odom_theta ipc_timestamp ipc_hostname "
                      "logger_timestamp")
        t, s, lt = line.stamps(7)
        return TruePos(line.pose(1, "true"), line.pose(4, "odom"), t, s, lt, line.lineno)
    return None  # SYNC, NEFF, unknown message types: ignored (CARMEN readers skip what they don't know)


def iter_records(path: str | Path, *, lenient: bool = False, stats: dict | None = None) -> Iterator:
    """Stream the records of a CARMEN log: :class:`Param`, :class:`Odom`, :class:`Laser`, :class:`TruePos`,
    :class:`Comment`.

    Parameters
    ----------
    path : str or Path
        ``.log``, ``.clf``, optionally ``.gz`` / ``.bz2`` compressed.
    lenient : bool
        Skip malformed lines instead of raising; the number skipped is added to ``stats["skipped"]`` and the
        first error kept in ``stats["first_error"]``.
    """
    path = str(path)
    if stats is None:
        stats = {}
    stats.setdefault("skipped", 0)
    with open_text(path) as fh:
        lineno = 0
        while True:
            try:
                raw = fh.readline()
            except (EOFError, OSError) as err:  # truncated compressed stream
                if lenient:
                    stats["skipped"] += 1
                    stats.setdefault("first_error", f"{path}:{lineno + 1}: {err}")
                    return
                raise InputError(f"compressed stream ends early or is corrupt ({err})", path,
                                 lineno + 1) from None
            if not raw:
                return
            lineno += 1
            s = raw.strip()
            if not s:
                continue
            if s.startswith("#"):
                yield Comment(s[1:].strip(), lineno)
                continue
            tok = s.split()
            if not raw.endswith("\n") and tok[0] in KNOWN_TYPES:
                # the logger ends every record with a newline: a last line without one is a file cut in the
                # middle of a record (possibly inside its last number, which would still parse)
                err = InputError("the last line has no end of line: the file is cut inside this record "
                                 "(--lenient skips it)", path, lineno, tok[0])
                if not lenient:
                    raise err
                stats["skipped"] += 1
                stats.setdefault("first_error", str(err))
                return
            try:
                rec = _parse(_Line(tok, path, lineno))
            except InputError as err:
                if not lenient:
                    raise
                stats["skipped"] += 1
                stats.setdefault("first_error", str(err))
                continue
            if rec is not None:
                yield rec


# --------------------------------------------------------------------------------------------- ScanLog
def read_scanlog(path: str | Path, *, laser: str | None = None, lenient: bool = False,
                 max_range: float | None = None, pose_frame: str = "auto",
                 truepos_max_gap: float = 1.0) -> ScanLog:
    """Read all scans of one laser of a CARMEN log into a :class:`~dyngrid.io.scanlog.ScanLog`.

    Parameters
    ----------
    path : str or Path
    laser : {"FLASER", "RLASER", "ROBOTLASER1"}, optional
        Which laser to read; default: the first laser message type found.
    lenient : bool
        Skip (and count in ``ScanLog.skipped``) malformed lines and scans whose beam count differs from the
        first scan, instead of raising :class:`InputError`.
    max_range : float, optional
        Readings ``>= max_range`` mean "no return".  Default: ROBOTLASER1's own maximum, else
        ``PARAM robot_front_laser_max``, else the largest reading in the log.
    pose_frame : {"auto", "laser", "robot"}
        What FLASER ``x y theta`` holds (see module docstring).  ``pose`` in the result is always the robot pose.
    truepos_max_gap : float
        TRUEPOS poses are interpolated to each scan's timestamp from the bracketing TRUEPOS records when they
        lie at most this far apart [s]; scans without such records get NaN rows.
    """
    if pose_frame not in ("auto", "laser", "robot"):
        raise ValueError(f"pose_frame must be auto, laser or robot, got {pose_frame!r}")
    if laser is not None and laser not in LASER_TYPES:
        raise InputError(f"unknown laser message type {laser!r}; valid: {', '.join(LASER_TYPES)}",
                         path, field="laser")
    stats: dict = {}
    params: dict = {}
    rng_rows, ts, stamps, lts, odom, pose, lines = [], [], [], [], [], [], []
    tp_t, tp_pose = [], []
    msg_max = None
    kind = laser
    nbeams = None
    geom = None
    offsets = []
    skipped_beams = 0
    for rec in iter_records(path, lenient=lenient, stats=stats):
        if isinstance(rec, Laser):
            if kind is None:
                kind = rec.kind
            if rec.kind != kind:
                continue
            if nbeams is None:
                nbeams = rec.ranges.size
                geom = (rec.angle_min, rec.angle_increment)
                msg_max = rec.max_range
            elif rec.ranges.size != nbeams:
                if lenient:
                    skipped_beams += 1
                    continue
                raise InputError(f"beam count changes mid-log: {rec.ranges.size} beams, the first scan had "
                                 f"{nbeams}", path, rec.line, f"{rec.kind} num_readings")
            rng_rows.append(rec.ranges)
            ts.append(rec.timestamp)
            stamps.append(rec.stamp)
            lts.append(rec.logger_timestamp)
            odom.append(rec.odom)
            pose.append(rec.pose)
            lines.append(rec.line)
            if rec.laser_pose_in_message is not None:
                offsets.append(ominus(np.array(rec.pose), np.array(rec.laser_pose_in_message)))
        elif isinstance(rec, TruePos):
            tp_t.append(rec.timestamp)
            tp_pose.append(rec.pose)
        elif isinstance(rec, Param):
            params[rec.name] = rec.value
    if not rng_rows:
        raise InputError(f"no {kind or 'laser'} scans found", path)

    # Laser mounting offset.
    if kind == "ROBOTLASER1" and offsets:
        offset = tuple(float(v) for v in np.median(np.array(offsets), axis=0))
    else:
        pname = "robot_rearlaser_offset" if kind == "RLASER" else "robot_frontlaser_offset"
        try:
            offset = (float(params.get(pname, 0.0)), 0.0, math.pi if kind == "RLASER" else 0.0)
            if not math.isfinite(offset[0]):
                raise ValueError
        except ValueError:
            raise InputError(f"PARAM {pname} is not a number: {params[pname]!r}", path, field=pname) from None
        if kind == "RLASER":
            offset = (offset[0], 0.0, 0.0)  # RLASER angles already include the π turn

    ranges = np.vstack(rng_rows)
    odom_a = np.array(odom, dtype=np.float64)
    pose_a = np.array(pose, dtype=np.float64)
    if kind != "ROBOTLASER1" and offset[0] != 0.0 and pose_frame != "robot":
        # CARMEN writes the laser pose in x y theta; remove the offset to get the robot pose.
        is_laser = np.ones(len(pose_a), dtype=bool)
        if pose_frame == "auto":
            is_laser = np.any(np.abs(pose_a - odom_a) > 1e-9, axis=1)
        inv = ominus(np.array(offset), np.zeros(3))
        pose_a[is_laser] = oplus(pose_a[is_laser], inv[None, :])

    if max_range is None:
        if msg_max is not None:
            max_range = msg_max
        elif "robot_front_laser_max" in params and kind != "RLASER":
            text = params["robot_front_laser_max"]
            if not _NUMBER.match(text) or not math.isfinite(float(text)):
                raise InputError(f"PARAM robot_front_laser_max must be a finite number of metres, got {text!r} "
                                 "(give --max-range to override it)", path, field="robot_front_laser_max")
            max_range = float(text)
        else:
            max_range = float(ranges.max())
    if not (max_range > 0) or not math.isfinite(max_range):
        raise InputError(f"max range must be a positive finite number, got {max_range}", path, field="max_range")

    t = np.array(ts, dtype=np.float64)
    true_pose = None
    if tp_t:
        true_pose = _interpolate_poses(np.array(tp_t), np.array(tp_pose, dtype=np.float64), t,
                                       truepos_max_gap)
    return ScanLog(
        timestamps=t, ranges=ranges, odom=odom_a, pose=pose_a,
        laser=LaserConfig(num_beams=int(ranges.shape[1]), angle_min=float(geom[0]),
                          angle_increment=float(geom[1]), max_range=float(max_range), offset=offset),
        stamp_strings=stamps, logger_timestamps=np.array(lts, dtype=np.float64), true_pose=true_pose,
        params=params, source=str(path), lines=np.array(lines, dtype=np.int64),
        skipped=int(stats.get("skipped", 0)) + skipped_beams)


def _interpolate_poses(t_src: np.ndarray, p_src: np.ndarray, t: np.ndarray, max_gap: float) -> np.ndarray:
    """SE(2)-linear interpolation of poses ``p_src`` at times ``t_src`` to times ``t`` (NaN beyond ``max_gap``)."""
    order = np.argsort(t_src, kind="stable")
    t_src, p_src = t_src[order], p_src[order]
    out = np.full((t.size, 3), np.nan)
    j = np.searchsorted(t_src, t, side="left")
    for k in range(t.size):
        i = j[k]
        if i < t_src.size and abs(t_src[i] - t[k]) <= 1e-9:
            out[k] = p_src[i]
            continue
        if i == 0 or i >= t_src.size:
            if i < t_src.size and abs(t_src[i] - t[k]) <= 1e-3:
                out[k] = p_src[i]
            elif i > 0 and abs(t_src[i - 1] - t[k]) <= 1e-3:
                out[k] = p_src[i - 1]
            continue
        t0, t1 = t_src[i - 1], t_src[i]
        if t1 - t0 > max_gap:
            continue
        a = (t[k] - t0) / (t1 - t0)
        p0, p1 = p_src[i - 1], p_src[i]
        out[k, :2] = p0[:2] + a * (p1[:2] - p0[:2])
        out[k, 2] = wrap_angle(p0[2] + a * wrap_angle(p1[2] - p0[2]))
    return out


# --------------------------------------------------------------------------------------------- writer
def _f(v: float, digits: int = 6) -> str:
    s = f"{v:.{digits}f}"
    return "0.000000"[: digits + 2] if s in ("-0." + "0" * digits,) else s


class CarmenWriter:
    """Write a CARMEN log (plain, ``.gz`` or ``.bz2``); use as a context manager.

    Numbers are written with fixed precision (poses 6 decimals, ranges 3 decimals [mm], stamps 6 decimals),
    so the same data gives byte-identical files.  ``hostname`` fills the ``ipc_hostname`` field; the logger
    timestamp is the ipc timestamp minus ``t0`` (the first timestamp written, unless given).
    """

    def __init__(self, path: str | Path, hostname: str = "dyngrid", t0: float | None = None,
                 range_digits: int = 3):
        self.path = str(path)
        self.hostname = hostname
        self.t0 = t0
        self.range_digits = range_digits
        from dyngrid.io.outputs import atomic_path

        # written to a temporary file beside ``path``, renamed over it on close: an interrupted run leaves the
        # old file or none (a ``with`` block that raises discards the temporary file)
        self._atomic = atomic_path(self.path)
        self._fh = open_text(self._atomic.__enter__(), "wt")

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close(exc if exc and exc[0] is not None else None)

    def close(self, exc=None):
        """Finish the file (``exc``: the exception that ends a ``with`` block; the file is then discarded)."""
        if self._fh is not None:
            self._fh.close()
            self._fh = None
            if exc is None:
                self._atomic.__exit__(None, None, None)
            else:
                try:
                    self._atomic.__exit__(*exc)
                except BaseException:
                    pass

    def _stamp(self, t: float) -> str:
        if self.t0 is None:
            self.t0 = t
        return f"{_f(t)} {self.hostname} {_f(t - self.t0)}"

    @staticmethod
    def _pose(p) -> str:
        return " ".join(_f(float(v)) for v in p)

    def comment(self, text: str):
        for ln in str(text).splitlines() or [""]:
            self._fh.write(f"# {ln}\n")

    def header(self):
        """The usual CARMEN header comment block."""
        self.comment("CARMEN Logfile\nfile format is one message per line\n"
                     "message_name [message contents] ipc_timestamp ipc_hostname logger_timestamp\n"
                     "message formats defined: PARAM SYNC ODOM FLASER RLASER TRUEPOS\n"
                     "PARAM param_name param_value\n"
                     "ODOM x y theta tv rv accel\n"
                     "FLASER num_readings [range_readings] x y theta odom_x odom_y odom_theta\n"
                     "TRUEPOS true_x true_y true_theta odom_x odom_y odom_theta")

    def param(self, name: str, value, t: float = 0.0):
        if any(c.isspace() for c in str(name)) or any(c.isspace() for c in str(value)):
            raise ValueError("PARAM name and value must not contain white space")
        self._fh.write(f"PARAM {name} {value} {self.hostname} {_f(t)}\n")

    def odom(self, pose, tv: float, rv: float, t: float, accel: float = 0.0):
        self._fh.write(f"ODOM {self._pose(pose)} {_f(tv)} {_f(rv)} {_f(accel)} {self._stamp(t)}\n")

    def _ranges(self, ranges) -> tuple[int, str]:
        """Number of readings and their text (``range_digits`` decimals); checks them."""
        r = np.asarray(ranges, dtype=np.float64)
        if r.ndim != 1 or not np.all(np.isfinite(r)) or np.any(r < 0):
            raise ValueError("ranges must be a 1-D array of finite, non-negative numbers")
        d = self.range_digits
        return r.size, " ".join(f"{v:.{d}f}" for v in r)

    def flaser(self, ranges, pose, odom, t: float, kind: str = "FLASER"):
        n, rs = self._ranges(ranges)
        self._fh.write(f"{kind} {n} {rs} {self._pose(pose)} {self._pose(odom)} {self._stamp(t)}\n")

    def robotlaser1(self, ranges, angle_min: float, angle_increment: float, max_range: float, laser_pose,
                    robot_pose, t: float):
        """A ROBOTLASER1 record: any field of view, the laser and robot poses explicit, no remissions."""
        n, rs = self._ranges(ranges)
        fov = angle_increment * max(n - 1, 1)
        self._fh.write(f"ROBOTLASER1 0 {angle_min!r} {fov!r} {angle_increment!r} {float(max_range)!r} 0.01 0 "
                       f"{n} {rs} 0 {self._pose(laser_pose)} {self._pose(robot_pose)} 0 0 0 0 0 "
                       f"{self._stamp(t)}\n")

    def truepos(self, true_pose, odom, t: float):
        self._fh.write(f"TRUEPOS {self._pose(true_pose)} {self._pose(odom)} {self._stamp(t)}\n")


def flaser_layout(laser: LaserConfig, tol: float = 1e-6) -> bool:
    """Whether FLASER can hold this laser: beams over 180° in CARMEN's layout (to ``tol`` rad: a ROS
    LaserScan stores its angles as float32) and a forward-only offset."""
    amin, inc = flaser_angles(laser.num_beams)
    return (abs(laser.angle_min - amin) <= tol and abs(laser.angle_increment - inc) <= tol / laser.num_beams
            and abs(laser.offset[1]) <= 1e-12 and abs(laser.offset[2]) <= 1e-12)


def write_scanlog(path: str | Path, log: ScanLog, *, hostname: str = "dyngrid", odom: bool = True,
                  truepos: bool = True, kind: str = "auto"):
    """Write a :class:`ScanLog` as FLASER or ROBOTLASER1 (+ ODOM, + TRUEPOS where known) records.

    FLASER (``kind="FLASER"``, and ``"auto"`` when :func:`flaser_layout` allows it): the laser pose (robot pose
    ⊕ laser offset) goes into ``x y theta`` as CARMEN does, and ``PARAM robot_frontlaser_offset`` /
    ``robot_front_laser_max`` record the laser geometry.  ROBOTLASER1 (any other laser, e.g. a 270° scanner
    from a ROS bag): start angle, resolution, maximum range and the laser and robot poses in every record; the
    robot pose written is ``log.pose``, and since the reader takes ROBOTLASER1's robot pose as the odometry too,
    a log whose ``pose`` differs from its ``odom`` reads back with ``odom = pose`` (the ODOM records keep the
    odometry in the file).
    """
    if kind not in ("auto", "FLASER", "ROBOTLASER1"):
        raise ValueError(f"kind must be auto, FLASER or ROBOTLASER1, got {kind!r}")
    if kind == "auto":
        kind = "FLASER" if flaser_layout(log.laser) else "ROBOTLASER1"
    n = log.num_beams
    amin, inc = flaser_angles(n)
    if kind == "FLASER" and not flaser_layout(log.laser):
        if abs(log.laser.offset[1]) > 1e-12 or abs(log.laser.offset[2]) > 1e-12:
            raise ValueError("FLASER supports only a forward laser offset (y = theta = 0)")
        raise ValueError(f"FLASER needs beams spread over 180° ({n} beams: angle_min {amin}, increment {inc})")
    laser_pose = log.laser_poses("pose")
    t0 = float(log.logger_timestamps[0]) if log.logger_timestamps is not None else None
    t0 = float(log.timestamps[0]) - (t0 if t0 is not None else 0.0)
    with CarmenWriter(path, hostname=hostname, t0=t0) as w:
        w.header()
        if kind == "FLASER":
            w.param("robot_frontlaser_offset", repr(float(log.laser.offset[0])))
            w.param("robot_front_laser_max", repr(float(log.laser.max_range)))
        for i in range(len(log)):
            t = float(log.timestamps[i])
            if odom:
                w.odom(log.odom[i], 0.0, 0.0, t)
            if truepos and log.true_pose is not None and np.all(np.isfinite(log.true_pose[i])):
                w.truepos(log.true_pose[i], log.odom[i], t)
            if kind == "FLASER":
                w.flaser(log.ranges[i], laser_pose[i], log.odom[i], t)
            else:
                w.robotlaser1(log.ranges[i], log.laser.angle_min, log.laser.angle_increment,
                              log.laser.max_range, laser_pose[i], log.pose[i], t)

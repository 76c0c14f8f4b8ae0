"""The world model of the simulator and its YAML description.

A world has three kinds of objects:

* **static** geometry, present at all times: polygons (building walls, kiosks), rectangles, circles (lamp
  posts, trees, bollards), zero-thickness polylines and fences of posts (a row of small circles along a
  polyline, with gaps wherever the polyline is split);
* **semi-static** objects with schedules: present during the intervals ``[t0, t1)`` [s since midnight] at a
  fixed pose (parked cars, pallets).  *Within a session they do not change*: an object is part of a session
  when one of its intervals contains the session's start time (the ground-truth map of that session is drawn
  from the same rule, so map and laser always agree);
* **dynamic** objects moving during a session along a timed path ``(t, x, y)`` (pedestrians, a driving car):
  present from the first to the last time of the path, positions linearly interpolated, a rectangle's heading
  follows its direction of travel.

Geometry is kept as what the laser and the rasteriser need: closed filled polygons (their edges are laser
segments), bare segments, and circles.  Coordinates are world metres; yaw in radians.

YAML layout (every key is checked; an unknown key, a polygon with fewer than 3 points, a schedule interval that
ends before it starts, or a path whose times do not increase raise :class:`~dyngrid.errors.InputError` naming
the file, the line and the object)::

    name: warehouse
    bounds: [xmin, ymin, xmax, ymax]      # extent of the maps [m]
    resolution: 0.1                       # map cell [m]
    static:
      - {name: wall-n, polygon: [[0, 9.8], [20, 9.8], [20, 10], [0, 10]]}
      - {name: rack-1, rectangle: {center: [5, 5], size: [8, 1.2], yaw: 0}}
      - {name: pillar, circle: {center: [10, 2], radius: 0.2}}
      - {name: rail, polyline: {points: [[1, 1], [4, 1]]}}
      - {name: fence, posts: {points: [[0, 0], [20, 0]], spacing: 2.0, radius: 0.05}}
    semi_static:
      - {name: pallet-1, rectangle: {center: [12, 4], size: [1.2, 1.0]}, present: [["08:00", "11:30"]]}
    dynamic:
      - {name: walker, circle: {radius: 0.2}, path: [["08:00:10", 2, 2], ["08:00:40", 18, 2]]}
    robot: {route: [[1, 3], [19, 3], [19, 7], [1, 7]], speed: 0.8, turn_rate: 0.8}
    laser: {beams: 180, max_range: 30, sigma: 0.02, rate_hz: 5}
    odometry: {trans_scale_error: 0.01}
    sessions: [{name: s1, start: "08:00"}, {name: s2, start: "12:00", route: [[1, 3], [19, 3]]}]

Times are seconds since midnight or ``"HH:MM"`` / ``"HH:MM:SS"`` strings.

**Days.**  ``dyngrid simulate world W.yaml --days N`` runs the sessions at the same hours on ``N`` consecutive
days from ``start_date`` (top-level key, ``"YYYY-MM-DD"``, default 2026-06-01, a Monday).  A semi-static
object's ``present`` is either a list of intervals (the same every day) or a per-day schedule::

    present:
      weekdays: [["08:00", "17:00"]]        # Monday to Friday
      sat: [["09:00", "12:00"]]             # mon tue wed thu fri sat sun: one day of the week
      dates: {"2026-06-03": []}             # one date (an empty list: absent that day)

with the keys ``daily``, ``weekdays``, ``weekend``, ``mon`` … ``sun`` and ``dates``; for a given date the most
specific key that is given applies (``dates``, then the day of the week, then ``weekdays`` / ``weekend``, then
``daily``); none: absent that day.  Dynamic objects move along their paths every day.
"""

from __future__ import annotations

import datetime
import math
import re
from dataclasses import dataclass, field, replace
from pathlib import Path

import numpy as np

from dyngrid.errors import InputError
from dyngrid.limits import (MAX_BEAMS, MAX_COORDINATE_M, MAX_GRID_CELLS, MAX_READINGS_PER_SESSION,
                            MAX_SCANS_PER_SESSION)
from dyngrid.sim import schema

STATIC, SEMI_STATIC, DYNAMIC = 0, 1, 2
#: The date of the first simulated day unless the world file gives ``start_date`` (a Monday).
DEFAULT_START_DATE = datetime.date(2026, 6, 1)
WEEKDAY_KEYS = ("mon", "tue", "wed", "thu", "fri", "sat", "sun")
SCHEDULE_KEYS = ("daily", "weekdays", "weekend", *WEEKDAY_KEYS, "dates")
CATEGORY_NAMES = ("static", "semi_static", "dynamic")
SHAPE_KEYS = ("polygon", "rectangle", "circle", "polyline", "posts")


# --------------------------------------------------------------------------------------------- shapes
@dataclass(frozen=True)
class Shape:
    """Geometry of one object in its own placement.

    Attributes
    ----------
    polygons : tuple of (n, 2) float64 arrays
        Closed, filled polygons [m] (vertex order free; the last vertex connects to the first).
    segments : (m, 4) float64
        Bare zero-thickness segments ``(x0, y0, x1, y1)`` [m].
    circles : (k, 3) float64
        Filled discs ``(cx, cy, r)`` [m].
    """

    polygons: tuple = ()
    segments: np.ndarray = field(default_factory=lambda: np.zeros((0, 4)))
    circles: np.ndarray = field(default_factory=lambda: np.zeros((0, 3)))

    def edges(self) -> np.ndarray:
        """Every laser-visible segment: polygon edges and bare segments, ``(m, 4)`` [m]."""
        parts = [np.hstack([p, np.roll(p, -1, axis=0)]) for p in self.polygons]
        parts.append(self.segments)
        return np.vstack(parts) if parts else np.zeros((0, 4))

    def bbox(self) -> tuple[float, float, float, float]:
        pts = [p for p in self.polygons]
        if len(self.segments):
            pts.append(self.segments[:, :2])
            pts.append(self.segments[:, 2:])
        lo, hi = [], []
        if pts:
            allp = np.vstack(pts)
            lo.append(allp.min(axis=0))
            hi.append(allp.max(axis=0))
        if len(self.circles):
            lo.append((self.circles[:, :2] - self.circles[:, 2:3]).min(axis=0))
            hi.append((self.circles[:, :2] + self.circles[:, 2:3]).max(axis=0))
        lo = np.min(lo, axis=0)
        hi = np.max(hi, axis=0)
        return float(lo[0]), float(lo[1]), float(hi[0]), float(hi[1])


def rectangle_polygon(center, size, yaw: float = 0.0) -> np.ndarray:
    """Corners ``(4, 2)`` [m] of a ``size = (sx, sy)`` rectangle centred at ``center``, turned by ``yaw`` [rad].

    ``sx`` runs along the rectangle's own x axis (the heading ``yaw``), ``sy`` across it.
    """
    hx, hy = 0.5 * float(size[0]), 0.5 * float(size[1])
    local = np.array([[-hx, -hy], [hx, -hy], [hx, hy], [-hx, hy]])
    c, s = math.cos(yaw), math.sin(yaw)
    rot = np.array([[c, -s], [s, c]])
    return local @ rot.T + np.asarray(center, dtype=float)[None, :]


def posts_along(points: np.ndarray, spacing: float, radius: float) -> np.ndarray:
    """Fence posts ``(k, 3)``: discs of ``radius`` every ``spacing`` [m] along a polyline (ends included)."""
    out = []
    for a, b in zip(points[:-1], points[1:]):
        length = float(np.hypot(*(b - a)))
        n = max(1, int(math.floor(length / spacing + 1e-9)))
        for i in range(n):
            out.append(a + (b - a) * (i * spacing / length if length > 0 else 0.0))
    out.append(points[-1])
    xy = np.array(out)
    # drop duplicates where a segment ends exactly on the next one's first post
    keep = np.ones(len(xy), dtype=bool)
    keep[1:] = np.hypot(*(xy[1:] - xy[:-1]).T) > 1e-9
    xy = xy[keep]
    return np.hstack([xy, np.full((len(xy), 1), float(radius))])


# --------------------------------------------------------------------------------------------- objects
@dataclass(frozen=True)
class StaticObject:
    name: str
    shape: Shape
    kind: str  # the YAML shape key, e.g. "polygon"


@dataclass(frozen=True)
class DaySchedule:
    """A per-day ``present`` schedule: intervals ``(n, 2)`` [s since midnight] under each given key of
    :data:`SCHEDULE_KEYS` (``dates`` maps ISO dates to intervals); see the module docstring."""

    by_key: dict  # key -> (n, 2) array, for the keys given (not "dates")
    dates: dict  # datetime.date -> (n, 2) array

    def intervals(self, date: datetime.date) -> np.ndarray:
        """The intervals that apply on ``date`` (``(0, 2)``: absent that day)."""
        if date in self.dates:
            return self.dates[date]
        wd = date.weekday()
        for key in (WEEKDAY_KEYS[wd], "weekend" if wd >= 5 else "weekdays", "daily"):
            if key in self.by_key:
                return self.by_key[key]
        return np.zeros((0, 2))


@dataclass(frozen=True)
class SemiStaticObject:
    """An object present at a fixed pose during the intervals ``present`` ``(n, 2)`` [s since midnight] of
    the simulated day (``schedule``: the per-day schedule they were taken from, if the file gave one)."""

    name: str
    shape: Shape
    kind: str
    present: np.ndarray
    schedule: DaySchedule | None = None

    def present_at(self, t: float) -> bool:
        p = self.present
        return bool(np.any((p[:, 0] <= t) & (t < p[:, 1])))


@dataclass(frozen=True)
class DynamicObject:
    """A moving disc (``radius``) or rectangle (``size`` along/across its heading) on a timed path.

    ``path`` is ``(T, 3)``: ``(t [s since midnight], x [m], y [m])`` with strictly increasing ``t``.
    """

    name: str
    kind: str  # "circle" or "rectangle"
    radius: float
    size: tuple
    path: np.ndarray

    def state_at(self, t: np.ndarray):
        """Positions ``(N, 2)``, headings ``(N,)`` [rad] and presence ``(N,)`` at times ``t`` [s]."""
        t = np.asarray(t, dtype=float)
        tp, xp, yp = self.path[:, 0], self.path[:, 1], self.path[:, 2]
        x = np.interp(t, tp, xp)
        y = np.interp(t, tp, yp)
        seg = np.clip(np.searchsorted(tp, t, side="right") - 1, 0, len(tp) - 2)
        dx = xp[seg + 1] - xp[seg]
        dy = yp[seg + 1] - yp[seg]
        # heading of the segment being travelled; while standing still keep the last moving heading
        heads = np.arctan2(np.diff(yp), np.diff(xp))
        moving = np.hypot(np.diff(xp), np.diff(yp)) > 1e-9
        last = np.zeros(len(heads))
        cur = heads[np.argmax(moving)] if moving.any() else 0.0
        for i in range(len(heads)):
            if moving[i]:
                cur = heads[i]
            last[i] = cur
        yaw = np.where(np.hypot(dx, dy) > 1e-9, np.arctan2(dy, dx), last[seg])
        present = (t >= tp[0]) & (t <= tp[-1])
        return np.stack([x, y], axis=-1), yaw, present


# --------------------------------------------------------------------------------------------- config
@dataclass(frozen=True)
class LaserSpec:
    """Simulated planar laser (defaults: a SICK LMS-like 180 beams over 180° at 1°, CARMEN FLASER layout).

    Parameters
    ----------
    beams : int
        Number of beams; beam ``i`` at ``−90° + i·fov/beams`` (CARMEN FLASER convention for even counts).
    fov_deg : float
        Field of view [deg].
    max_range : float
        Maximum range [m]; no return and dropouts are reported as this value.
    sigma : float
        Standard deviation of the Gaussian range noise [m].
    p_dropout : float
        Probability that a beam with a return reports max range instead.
    p_spurious : float
        Probability of a spurious short reading, uniform in ``[min_range, true range)``.
    min_range : float
        Smallest reading [m].
    rate_hz : float
        Scan rate [Hz].
    offset : float
        Forward mounting offset of the laser on the robot [m] (CARMEN ``robot_frontlaser_offset``).
    """

    beams: int = 180
    fov_deg: float = 180.0
    max_range: float = 30.0
    sigma: float = 0.02
    p_dropout: float = 0.005
    p_spurious: float = 0.002
    min_range: float = 0.05
    rate_hz: float = 5.0
    offset: float = 0.0

    @property
    def angles(self) -> np.ndarray:
        inc = math.radians(self.fov_deg) / self.beams
        return -0.5 * math.radians(self.fov_deg) + inc * np.arange(self.beams, dtype=np.float64)


@dataclass(frozen=True)
class OdometrySpec:
    """Odometry error of the simulated robot.

    Systematic part (calibration errors, fixed for the robot): measured translation = true ·
    ``(1 + trans_scale_error)``, measured rotation = true · ``(1 + rot_scale_error)`` plus ``drift_per_m``
    [rad/m] of heading per metre driven (unequal wheel radii).  Random part: the variances of
    *Probabilistic Robotics* Table 5.6 per scan interval, ``α1 δrot² + α2 δtrans²`` for the rotations and
    ``α3 δtrans² + α4 (δrot1² + δrot2²)`` for the translation.  The defaults give a few metres and 5–15° of
    dead-reckoning drift over a 150 m session (the day's manifest reports the measured figures).
    """

    trans_scale_error: float = 0.01
    rot_scale_error: float = 0.005
    drift_per_m: float = 0.0005
    alpha1: float = 0.002
    alpha2: float = 0.0001
    alpha3: float = 0.0004
    alpha4: float = 0.0001


@dataclass(frozen=True)
class RobotSpec:
    """Differential-drive robot following a route: turn in place towards the next waypoint at
    ``turn_rate`` [rad/s], then drive straight at ``speed`` [m/s]."""

    route: np.ndarray | None = None
    speed: float = 0.8
    turn_rate: float = 0.8


@dataclass(frozen=True)
class SessionSpec:
    name: str
    start: float  # [s since midnight]
    route: np.ndarray | None = None
    speed: float | None = None


@dataclass
class World:
    """A simulated place: bounds of its maps, objects, robot, sensors and sessions."""

    name: str
    bounds: tuple  # (xmin, ymin, xmax, ymax) [m]
    resolution: float
    static: list
    semi_static: list
    dynamic: list
    robot: RobotSpec
    laser: LaserSpec
    odometry: OdometrySpec
    sessions: list
    parking: dict | None = None
    source: str | None = None
    start_date: datetime.date = DEFAULT_START_DATE

    def on_date(self, date: datetime.date) -> "World":
        """The world of one day: every per-day ``present`` schedule resolved for ``date``."""
        semi = [replace(o, present=o.schedule.intervals(date)) if o.schedule is not None else o
                for o in self.semi_static]
        return replace(self, semi_static=semi)

    def objects(self) -> list:
        """All objects in id order: static, then semi-static, then dynamic (ids index this list)."""
        return list(self.static) + list(self.semi_static) + list(self.dynamic)

    def category_of_ids(self) -> np.ndarray:
        """Category (STATIC, SEMI_STATIC, DYNAMIC) of every object id, int8."""
        return np.array([STATIC] * len(self.static) + [SEMI_STATIC] * len(self.semi_static)
                        + [DYNAMIC] * len(self.dynamic), dtype=np.int8)

    def semi_static_present(self, t: float) -> np.ndarray:
        """Boolean mask over ``semi_static`` of the objects present at time ``t`` [s]."""
        return np.array([o.present_at(t) for o in self.semi_static], dtype=bool)


# --------------------------------------------------------------------------------------------- YAML
def _shape(d, ctx, where, *, placed=True) -> tuple[str, Shape | dict]:
    """Parse the one shape key of an object.  ``placed=False`` (dynamic): no centre, return the parameters."""
    keys = [k for k in SHAPE_KEYS if k in d]
    if len(keys) != 1:
        allowed = ("circle", "rectangle") if not placed else SHAPE_KEYS
        raise ctx.err(f"needs exactly one shape key of {', '.join(allowed)}, got {len(keys)}", d, where)
    kind = keys[0]
    v = d[kind]
    f = f"{where}.{kind}"
    if not placed:
        if kind == "circle":
            schema.check_keys(v, {"radius"}, ctx, f, required=("radius",))
            return kind, {"radius": schema.number(v["radius"], ctx, v, f + ".radius", positive=True)}
        if kind == "rectangle":
            schema.check_keys(v, {"size"}, ctx, f, required=("size",))
            size = schema.xy(v["size"], ctx, v, f + ".size")
            if np.any(size <= 0):
                raise ctx.err(f"size must be positive, got {size.tolist()}", v, f + ".size")
            return kind, {"size": (float(size[0]), float(size[1]))}
        raise ctx.err(f"a dynamic object must be a circle or a rectangle, got {kind!r}", d, f)
    if kind == "polygon":
        pts = schema.points(v, ctx, d, f, 3)
        area = 0.5 * abs(np.sum(pts[:, 0] * np.roll(pts[:, 1], -1) - np.roll(pts[:, 0], -1) * pts[:, 1]))
        if area <= 1e-12:
            raise ctx.err("polygon has zero area", d, f)
        return kind, Shape(polygons=(pts,))
    if kind == "rectangle":
        schema.check_keys(v, {"center", "size", "yaw"}, ctx, f, required=("center", "size"))
        c = schema.xy(v["center"], ctx, v, f + ".center")
        size = schema.xy(v["size"], ctx, v, f + ".size")
        if np.any(size <= 0):
            raise ctx.err(f"size must be positive, got {size.tolist()}", v, f + ".size")
        yaw = schema.number(v.get("yaw", 0.0), ctx, v, f + ".yaw")
        return kind, Shape(polygons=(rectangle_polygon(c, size, yaw),))
    if kind == "circle":
        schema.check_keys(v, {"center", "radius"}, ctx, f, required=("center", "radius"))
        c = schema.xy(v["center"], ctx, v, f + ".center")
        r = schema.number(v["radius"], ctx, v, f + ".radius", positive=True)
        return kind, Shape(circles=np.array([[c[0], c[1], r]]))
    if kind == "polyline":
        schema.check_keys(v, {"points"}, ctx, f, required=("points",))
        pts = schema.points(v["points"], ctx, v, f + ".points", 2)
        return kind, Shape(segments=np.hstack([pts[:-1], pts[1:]]))
    # posts
    schema.check_keys(v, {"points", "spacing", "radius"}, ctx, f, required=("points", "spacing", "radius"))
    pts = schema.points(v["points"], ctx, v, f + ".points", 2)
    sp = schema.number(v["spacing"], ctx, v, f + ".spacing", positive=True)
    r = schema.number(v["radius"], ctx, v, f + ".radius", positive=True)
    if 2 * r >= sp:
        raise ctx.err(f"posts of radius {r} overlap at spacing {sp}", v, f)
    return kind, Shape(circles=posts_along(pts, sp, r))


def _name(d, ctx, where, seen):
    n = d.get("name")
    if not isinstance(n, str) or not n.strip():
        raise ctx.err("every object needs a non-empty string 'name'", d, where + ".name")
    if n in seen:
        raise ctx.err(f"duplicate object name {n!r}", d, where + ".name")
    seen.add(n)
    return n


def _section(doc, key, ctx) -> list:
    """The list under ``key`` (empty when absent); anything but a list is an error naming the key."""
    v = doc.get(key)
    if v is None:
        return []
    if not isinstance(v, list):
        raise ctx.err(f"expected a list of objects, got {type(v).__name__}", doc, key)
    return v


def _check_session_scans(sessions, route, robot, laser, doc, ctx) -> None:
    """Refuse sessions with more than MAX_SCANS_PER_SESSION scans, or MAX_READINGS_PER_SESSION readings, before
    anything is simulated.  The count is a lower bound (the route's length at the session's speed, turns not
    counted, times ``laser.rate_hz``), so no valid world is refused; the simulator checks the exact count."""
    parking = doc.get("parking") if isinstance(doc.get("parking"), dict) else None
    for k, s in enumerate(sessions):
        r = s.route if s.route is not None else route
        speed = s.speed or robot.speed
        if r is not None:
            seconds = float(np.sum(np.hypot(*np.diff(r, axis=0).T))) / speed
        elif parking is not None and isinstance(parking.get("session_duration", 180.0), (int, float)):
            seconds = 0.85 * float(parking.get("session_duration", 180.0))  # the tour's length at its speed
        else:
            continue
        scans = seconds * laser.rate_hz
        where = "laser.rate_hz" if scans > MAX_SCANS_PER_SESSION else None
        if where is None and scans * laser.beams > MAX_READINGS_PER_SESSION:
            where = "laser.beams"
        if where is not None:
            raise ctx.err(f"session {s.name} would have at least {scans:,.0f} scans of {laser.beams} beams "
                          f"({seconds:,.0f} s at {laser.rate_hz:g} Hz); dyngrid simulates at most "
                          f"{MAX_SCANS_PER_SESSION:,} scans and {MAX_READINGS_PER_SESSION:,} readings per session "
                          "(dyngrid.limits)", doc.get("laser") if isinstance(doc.get("laser"), dict) else doc,
                          where)


def _intervals(pres, ctx, node, where: str, one_day: bool = False) -> np.ndarray:
    """A list of ``[t0, t1]`` intervals as an ``(n, 2)`` array; ``node`` gives the line.  ``one_day``: the
    intervals of a per-day schedule, which must lie within the day."""
    iv = []
    for j, p in enumerate(pres):
        fj = f"{where}[{j}]"
        if not isinstance(p, (list, tuple)) or len(p) != 2:
            raise ctx.err(f"an interval is [t0, t1], got {p!r}", node, fj)
        t0, t1 = schema.parse_time(p[0], ctx, node, fj), schema.parse_time(p[1], ctx, node, fj)
        if not t1 > t0:
            raise ctx.err(f"schedule ends before it starts ({p[0]!r} to {p[1]!r})", node, fj)
        if one_day and (t0 < 0 or t1 > 86400.0):
            raise ctx.err(f"an interval of a day lies within 00:00 and 24:00 (0 to 86400 s), got {p!r}", node, fj)
        iv.append((t0, t1))
    return np.array(iv, dtype=np.float64).reshape(-1, 2)


def parse_date(v, ctx, node, field: str) -> datetime.date:
    """A ``"YYYY-MM-DD"`` date (a YAML date value is accepted too)."""
    if isinstance(v, datetime.date) and not isinstance(v, datetime.datetime):
        return v
    if isinstance(v, str) and re.match(r"^\d{4}-\d{2}-\d{2}$", v.strip()):
        try:
            return datetime.date.fromisoformat(v.strip())
        except ValueError:
            pass
    raise ctx.err(f"expected a date 'YYYY-MM-DD', got {v!r}", node, field)


def _day_schedule(d: dict, ctx, where: str) -> DaySchedule:
    """A per-day ``present`` mapping (keys :data:`SCHEDULE_KEYS`) as a :class:`DaySchedule`."""
    schema.check_keys(d, set(SCHEDULE_KEYS), ctx, where)
    if not any(k in d for k in SCHEDULE_KEYS):
        raise ctx.err(f"a per-day schedule needs at least one of {', '.join(SCHEDULE_KEYS)}", d, where)
    by_key, dates = {}, {}
    for k in SCHEDULE_KEYS:
        if k not in d or k == "dates":
            continue
        v = d[k]
        if not isinstance(v, (list, tuple)):
            raise ctx.err(f"expected a list of [t0, t1] intervals (empty: absent), got {v!r}", d, f"{where}.{k}")
        by_key[k] = _intervals(v, ctx, d, f"{where}.{k}", one_day=True)
    if "dates" in d:
        dd = d["dates"]
        if not isinstance(dd, dict):
            raise ctx.err("dates maps 'YYYY-MM-DD' to a list of [t0, t1] intervals", d, f"{where}.dates")
        for k, v in dd.items():
            if k == schema.LINE_KEY:
                continue
            date = parse_date(k, ctx, dd, f"{where}.dates")
            if not isinstance(v, (list, tuple)):
                raise ctx.err(f"expected a list of [t0, t1] intervals (empty: absent), got {v!r}", dd,
                              f"{where}.dates.{k}")
            dates[date] = _intervals(v, ctx, dd, f"{where}.dates.{k}", one_day=True)
    return DaySchedule(by_key, dates)


def world_from_dict(doc: dict, path: str | Path | None = None) -> World:
    """Build and validate a :class:`World` from a parsed YAML document (see the module docstring)."""
    ctx = schema.Context(path)
    top = {"name", "bounds", "resolution", "static", "semi_static", "dynamic", "robot", "laser", "odometry",
           "sessions", "parking", "start_date"}
    schema.check_keys(doc, top, ctx, "", required=("bounds", "sessions"))
    start_date = (parse_date(doc["start_date"], ctx, doc, "start_date") if "start_date" in doc
                  else DEFAULT_START_DATE)
    name = doc.get("name", "world")
    if not isinstance(name, str):
        raise ctx.err("name must be a string", doc, "name")
    b = doc["bounds"]
    if not isinstance(b, (list, tuple)) or len(b) != 4:
        raise ctx.err(f"bounds must be [xmin, ymin, xmax, ymax], got {b!r}", doc, "bounds")
    bounds = tuple(schema.number(v, ctx, doc, "bounds") for v in b)
    if not (bounds[2] > bounds[0] and bounds[3] > bounds[1]):
        raise ctx.err(f"bounds need xmax > xmin and ymax > ymin, got {list(bounds)}", doc, "bounds")
    res = schema.number(doc.get("resolution", 0.1), ctx, doc, "resolution", positive=True)
    if max(abs(v) for v in bounds) > MAX_COORDINATE_M:
        raise ctx.err(f"bounds must lie within ±{MAX_COORDINATE_M:g} m (dyngrid.limits.MAX_COORDINATE_M), "
                      f"got {list(bounds)}", doc, "bounds")
    if res > min(bounds[2] - bounds[0], bounds[3] - bounds[1]):
        raise ctx.err(f"a cell of {res:g} m is larger than the bounds {list(bounds)}", doc, "resolution")
    cells = math.ceil((bounds[2] - bounds[0]) / res) * math.ceil((bounds[3] - bounds[1]) / res)
    if cells > MAX_GRID_CELLS:
        raise ctx.err(f"bounds and resolution make {cells:,} map cells, more than {MAX_GRID_CELLS:,} "
                      "(dyngrid.limits.MAX_GRID_CELLS); use a coarser resolution or smaller bounds", doc,
                      "resolution")
    seen: set = set()

    static = []
    for i, d in enumerate(_section(doc, "static", ctx)):
        w = f"static[{i}]"
        schema.check_keys(d, {"name"} | set(SHAPE_KEYS), ctx, w)
        n = _name(d, ctx, w, seen)
        kind, shp = _shape(d, ctx, f"{w} ({n})")
        static.append(StaticObject(n, shp, kind))

    semi = []
    for i, d in enumerate(_section(doc, "semi_static", ctx)):
        w = f"semi_static[{i}]"
        schema.check_keys(d, {"name", "present"} | set(SHAPE_KEYS), ctx, w, required=("present",))
        n = _name(d, ctx, w, seen)
        w = f"{w} ({n})"
        kind, shp = _shape(d, ctx, w)
        pres = d["present"]
        if isinstance(pres, dict):
            sched = _day_schedule(pres, ctx, w + ".present")
            semi.append(SemiStaticObject(n, shp, kind, sched.intervals(start_date), sched))
            continue
        if not isinstance(pres, (list, tuple)) or not pres:
            raise ctx.err("present must be a non-empty list of [t0, t1] intervals or a per-day schedule "
                          f"(a mapping with keys {', '.join(SCHEDULE_KEYS)})", d, w + ".present")
        semi.append(SemiStaticObject(n, shp, kind, _intervals(pres, ctx, d, w + ".present")))

    dyn = []
    for i, d in enumerate(_section(doc, "dynamic", ctx)):
        w = f"dynamic[{i}]"
        schema.check_keys(d, {"name", "path", "circle", "rectangle"}, ctx, w, required=("path",))
        n = _name(d, ctx, w, seen)
        w = f"{w} ({n})"
        kind, par = _shape(d, ctx, w, placed=False)
        ppath = d["path"]
        if not isinstance(ppath, (list, tuple)) or len(ppath) < 2:
            raise ctx.err("path must list at least 2 [t, x, y] points", d, w + ".path")
        rows = []
        for j, p in enumerate(ppath):
            fj = f"{w}.path[{j}]"
            if not isinstance(p, (list, tuple)) or len(p) != 3:
                raise ctx.err(f"a path point is [t, x, y], got {p!r}", d, fj)
            rows.append((schema.parse_time(p[0], ctx, d, fj), schema.number(p[1], ctx, d, fj),
                         schema.number(p[2], ctx, d, fj)))
        arr = np.array(rows, dtype=np.float64)
        bad = np.nonzero(np.diff(arr[:, 0]) <= 0)[0]
        if bad.size:
            raise ctx.err(f"path times must increase (point {bad[0] + 1} is not after point {bad[0]})", d,
                          f"{w}.path[{bad[0] + 1}]")
        dyn.append(DynamicObject(n, kind, par.get("radius", 0.0), par.get("size", (0.0, 0.0)), arr))

    rd = doc.get("robot") or {}
    schema.check_keys(rd, {"route", "speed", "turn_rate"}, ctx, "robot")
    route = schema.points(rd["route"], ctx, rd, "robot.route", 2) if "route" in rd else None
    robot = RobotSpec(route=route,
                      speed=schema.number(rd.get("speed", 0.8), ctx, rd, "robot.speed", positive=True),
                      turn_rate=schema.number(rd.get("turn_rate", 0.8), ctx, rd, "robot.turn_rate",
                                              positive=True))
    laser = schema.dataclass_from(doc.get("laser") or {}, LaserSpec, ctx, "laser", ints=("beams",))
    ld = doc.get("laser") or {}
    for k, lo, hi in (("p_dropout", 0, 1), ("p_spurious", 0, 1), ("fov_deg", 1e-6, 360.0)):
        schema.number(getattr(laser, k), ctx, ld, f"laser.{k}", lo=lo, hi=hi)
    for k in ("max_range", "rate_hz", "min_range"):
        schema.number(getattr(laser, k), ctx, ld, f"laser.{k}", positive=True)
    schema.number(laser.sigma, ctx, ld, "laser.sigma", nonneg=True)
    schema.integer(laser.beams, ctx, ld, "laser.beams", hi=MAX_BEAMS, limit="dyngrid.limits.MAX_BEAMS")
    odo = schema.dataclass_from(doc.get("odometry") or {}, OdometrySpec, ctx, "odometry")
    od = doc.get("odometry") or {}
    for k in ("alpha1", "alpha2", "alpha3", "alpha4"):
        schema.number(getattr(odo, k), ctx, od, f"odometry.{k}", nonneg=True)

    ss = doc["sessions"]
    if not isinstance(ss, (list, tuple)) or not ss:
        raise ctx.err("sessions must be a non-empty list", doc, "sessions")
    sessions = []
    snames = set()
    for i, d in enumerate(ss):
        w = f"sessions[{i}]"
        schema.check_keys(d, {"name", "start", "route", "speed"}, ctx, w, required=("start",))
        sname = d.get("name", f"s{i + 1:02d}")
        if not isinstance(sname, str) or not re.match(r"^[A-Za-z0-9_.-]+$", sname) or sname in snames:
            raise ctx.err(f"session name must be a unique word of letters, digits, _ . -, got {sname!r}", d,
                          w + ".name")
        snames.add(sname)
        sroute = schema.points(d["route"], ctx, d, w + ".route", 2) if "route" in d else None
        if sroute is None and route is None and doc.get("parking") is None:
            raise ctx.err("no route: give robot.route or a route for this session", d, w + ".route")
        spd = schema.number(d["speed"], ctx, d, w + ".speed", positive=True) if "speed" in d else None
        sessions.append(SessionSpec(sname, schema.parse_time(d["start"], ctx, d, w + ".start"), sroute, spd))
    _check_session_scans(sessions, route, robot, laser, doc, ctx)
    starts = [s.start for s in sessions]
    if any(b <= a for a, b in zip(starts[:-1], starts[1:])):
        raise ctx.err("session start times must increase", doc, "sessions")

    parking = doc.get("parking")
    if parking is not None:
        from dyngrid.sim.parking import validate_parking

        parking = validate_parking(parking, ctx)
    return World(name=name, bounds=bounds, resolution=res, static=static, semi_static=semi, dynamic=dyn,
                 robot=robot, laser=laser, odometry=odo, sessions=sessions, parking=parking,
                 source=None if path is None else str(path), start_date=start_date)


def load_world(path: str | Path) -> World:
    """Read and validate a world YAML file; mistakes raise :class:`InputError` naming file, line and key."""
    import yaml

    path = Path(path)
    try:
        text = path.read_text(encoding="utf-8")
    except UnicodeDecodeError as err:
        raise InputError(f"not a UTF-8 text file ({err})", path) from None
    try:
        doc = yaml.load(text, Loader=schema.line_loader())
    except yaml.YAMLError as err:
        mark = getattr(err, "problem_mark", None)
        line = mark.line + 1 if mark is not None else None
        raise InputError(f"YAML syntax error: {getattr(err, 'problem', err)}", path, line) from None
    if not isinstance(doc, dict):
        raise InputError("a world file must be a YAML mapping", path)
    return world_from_dict(doc, path)

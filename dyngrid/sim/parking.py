"""The parking-lot day: layout, the stochastic arrival/departure process, routes and pedestrians.

The lot (after the paper's Figs. 6 and 11, Tipaldi et al. 2013, §6.1–6.3: 369 × 456 cells at 0.1 m): 37 m × 46 m
with six rows of 12 spots (2.5 m × 5 m, 72 spots), back to back in the middle, three east–west driving lanes
joined by a cross lane along the west side, the entrance in the south-west corner.  The static structure is
poor in features on purpose: a 22 m building façade on the west, fence posts along the south and the
south-west, a ticket machine, six lamp posts, five trees; the north and east sides are open.

The day process (all times in hours since midnight; every parameter lives in ``parking.process`` of the
world file):

* a few cars stay overnight (each spot with probability ``night_fraction``);
* arrivals form a non-homogeneous Poisson process with piecewise-constant rate ``arrival_rates``
  ([hour, cars per hour] steps; default peak 40/h from 8:00 to 9:30, midday turnover around 12–14);
* an arriving car takes a free spot with probability ∝ ``exp(−d / entrance_scale)``, ``d`` the distance of the
  spot from the entrance: the lot fills from the entrance corner;
* commuters (most arrivals before 10:00) leave at ``N(leave_mean, leave_sd)`` but not before
  ``leave_min`` (16:00); visitors stay a log-normal time (median ``visit_median`` h);
* cars are 1.6–2.0 m × 3.6–5.2 m, parked with lateral, longitudinal and heading jitter, and keep their pose
  while parked.

Each session the robot drives a tour of the lanes from one of the fixed ``places`` to another, a few pedestrians
walk between the entrance, the building door and parked cars, and sometimes a car drives in.

Over several days (``dyngrid simulate parking-lot --days N``; the parameters live in ``parking.days``,
:class:`DayVariation`) every day draws its own process: on weekdays the arrival schedule is shifted by
``N(0, peak_shift_sd)`` hours (the morning peak comes earlier or later) and its rates scaled by
``exp(N(0, volume_sd))``; ``regulars`` spots (drawn once per seed) hold the same car every weekday, arriving at
``N(regular_arrival_mean, regular_arrival_sd)`` and leaving as a commuter; on Saturdays and Sundays the rates
are scaled by ``weekend_volume`` and the regulars stay away.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, fields

import numpy as np

from dyngrid.sim import schema


LOT_VERSION = 1


@dataclass(frozen=True)
class ParkingProcess:
    """Parameters of the arrival/departure process (hours since midnight, metres)."""

    night_fraction: float = 0.05
    arrival_rates: tuple = ((0.0, 0.0), (6.0, 1.0), (7.0, 5.0), (8.0, 40.0), (9.5, 8.0), (11.0, 5.0),
                            (12.0, 12.0), (14.0, 4.0), (16.0, 2.0), (18.0, 1.0), (20.0, 0.0))
    entrance_scale: float = 8.0
    commuter_before_10: float = 0.85
    commuter_after_10: float = 0.3
    leave_mean: float = 17.3
    leave_sd: float = 0.9
    leave_min: float = 16.0
    visit_median: float = 1.2
    visit_sigma: float = 0.6
    visit_min: float = 0.25
    width: tuple = (1.6, 2.0)
    length: tuple = (3.6, 5.2)
    lateral_jitter: float = 0.2
    longitudinal_jitter: float = 0.25
    heading_jitter_deg: float = 3.0


@dataclass(frozen=True)
class DayVariation:
    """How the parking process varies from day to day (hours, cars; see the module docstring)."""

    peak_shift_sd: float = 0.3
    max_peak_shift: float = 1.0
    volume_sd: float = 0.2
    weekend_volume: float = 0.12
    regulars: int = 12
    regular_arrival_mean: float = 8.2
    regular_arrival_sd: float = 0.3


def day_process(proc: ParkingProcess, var: DayVariation, weekday: int, rng: np.random.Generator):
    """The process of one day (``weekday`` 0 = Monday) and whether the regulars come: the arrival steps
    shifted and scaled on weekdays, scaled by ``weekend_volume`` on weekends.  Returns
    ``(process, regulars_come, shift [h], volume)``."""
    from dataclasses import replace

    if weekday >= 5:
        shift, vol = 0.0, var.weekend_volume
    else:
        shift = float(np.clip(rng.normal(0.0, var.peak_shift_sd), -var.max_peak_shift, var.max_peak_shift))
        vol = float(math.exp(rng.normal(0.0, var.volume_sd)))
    steps = [(h if h == 0.0 else min(max(h + shift, 0.0), 23.99), lam * vol) for h, lam in proc.arrival_rates]
    hours = [h for h, _ in steps]
    if any(b <= a for a, b in zip(hours[:-1], hours[1:])):  # a shift pushed steps together: keep them unshifted
        steps = [(h, lam * vol) for h, lam in proc.arrival_rates]
        shift = 0.0
    return replace(proc, arrival_rates=tuple(steps)), weekday < 5, shift, vol


def regular_cars(spots: np.ndarray, n: int, proc: ParkingProcess, rng: np.random.Generator) -> list:
    """The regulars: ``n`` distinct spots drawn uniformly and the size ``(length, width)`` [m] of each one's
    car (the same car every weekday)."""
    n = min(int(n), len(spots))
    idx = np.sort(rng.choice(len(spots), size=n, replace=False)) if n else np.zeros(0, int)
    return [{"spot": int(k), "size": [float(rng.uniform(*proc.length)), float(rng.uniform(*proc.width))]}
            for k in idx]


# --------------------------------------------------------------------------------------------- layout
LANE_Y = (7.725, 22.975, 38.225)
CONNECTOR_X = 3.5
ROW_Y0 = {"A": 0.1, "B": 10.35, "C": 15.35, "D": 25.6, "E": 30.6, "F": 40.85}


def parking_lot_dict(sessions: int = 12, start_hour: float = 7.0, duration: float = 180.0,
                     max_range: float = 30.0, rate_hz: float = 5.0, every: float = 1.0, days: int = 1) -> dict:
    """The built-in parking-lot world as a world-file document (see :mod:`dyngrid.sim.world`).

    Parameters
    ----------
    sessions : int
        Number of hourly sessions.
    start_hour : float
        Hour at which the day's sessions begin (7 = 7:00).
    duration : float
        Target length of each session [s]; the robot's tour is cut to fit (at 0.6–0.9 m/s).
    max_range : float
        Laser maximum range [m].
    rate_hz : float
        Scan rate [Hz].
    every : float
        Hours between session starts (1: hourly, as in the paper).
    days : int
        Days to be simulated: above 1 the document has the ``parking.days`` section (:class:`DayVariation`).
    """
    if sessions < 1:
        raise ValueError("need at least one session")
    if not every > 0 or not (0 <= start_hour and start_hour + (sessions - 1) * every < 24):
        raise ValueError(f"sessions from {start_hour} h every {every} h must start before midnight")
    rows = [{"name": k, "origin": [6.5, y0], "count": 12, "pitch": 2.5, "depth": 5.0}
            for k, y0 in ROW_Y0.items()]
    static = [
        {"name": "building", "polygon": [[-0.4, 12.0], [0.0, 12.0], [0.0, 34.0], [-0.4, 34.0]]},
        {"name": "canopy-post-s", "circle": {"center": [0.8, 21.5], "radius": 0.12}},
        {"name": "canopy-post-n", "circle": {"center": [0.8, 24.5], "radius": 0.12}},
        {"name": "fence-south", "posts": {"points": [[6.6, -0.25], [37.2, -0.25]], "spacing": 2.55,
                                          "radius": 0.04}},
        {"name": "fence-west", "posts": {"points": [[-0.25, 1.0], [-0.25, 11.8]], "spacing": 1.8,
                                         "radius": 0.04}},
        {"name": "bollard-w", "circle": {"center": [0.3, -0.25], "radius": 0.1}},
        {"name": "bollard-e", "circle": {"center": [6.0, -0.25], "radius": 0.1}},
        {"name": "ticket-machine", "rectangle": {"center": [1.0, 6.0], "size": [0.5, 0.7], "yaw": 0.0}},
        {"name": "lamp-1", "circle": {"center": [6.2, 15.35], "radius": 0.15}},
        {"name": "lamp-2", "circle": {"center": [6.2, 30.6], "radius": 0.15}},
        {"name": "lamp-3", "circle": {"center": [36.85, 15.35], "radius": 0.15}},
        {"name": "lamp-4", "circle": {"center": [36.85, 30.6], "radius": 0.15}},
        {"name": "lamp-5", "circle": {"center": [12.0, 46.2], "radius": 0.15}},
        {"name": "lamp-6", "circle": {"center": [30.0, 46.2], "radius": 0.15}},
        {"name": "tree-1", "circle": {"center": [37.05, 3.0], "radius": 0.35}},
        {"name": "tree-2", "circle": {"center": [37.05, 8.5], "radius": 0.35}},
        {"name": "tree-3", "circle": {"center": [37.05, 24.0], "radius": 0.35}},
        {"name": "tree-4", "circle": {"center": [37.05, 39.5], "radius": 0.35}},
        {"name": "tree-5", "circle": {"center": [1.4, 44.8], "radius": 0.35}},
    ]
    hours = [start_hour + k * every for k in range(sessions)]
    sess = [{"name": f"s{k + 1:02d}_{int(h):02d}{int(round((h % 1) * 60)):02d}",
             "start": f"{int(h):02d}:{int(round((h % 1) * 60)):02d}"} for k, h in enumerate(hours)]
    proc = ParkingProcess()
    doc = {
        "name": "parking-lot",
        "bounds": [-0.5, -0.5, 37.5, 46.5],
        "resolution": 0.1,
        "static": static,
        "laser": {"beams": 180, "fov_deg": 180.0, "max_range": float(max_range), "sigma": 0.02,
                  "p_dropout": 0.005, "p_spurious": 0.002, "rate_hz": float(rate_hz)},
        "odometry": {"trans_scale_error": 0.01, "rot_scale_error": 0.005, "drift_per_m": 0.0005},
        "robot": {"speed": 0.75, "turn_rate": 0.8},
        "sessions": sess,
        "parking": {
            "rows": rows,
            "entrance": [CONNECTOR_X, 0.0],
            "connector": [[CONNECTOR_X, 1.5], [CONNECTOR_X, 44.5]],
            "lanes": [[[CONNECTOR_X, y], [35.5, y]] for y in LANE_Y],
            "places": [[CONNECTOR_X, 2.5], [CONNECTOR_X, 23.0], [CONNECTOR_X, 43.5]],
            "doors": [[0.4, 23.0], [CONNECTOR_X, -0.3]],
            "session_duration": float(duration),
            "speed_range": [0.6, 0.9],
            "pedestrians": [2, 4],
            "driving_car_probability": 0.5,
            "process": {f.name: (list(map(list, getattr(proc, f.name))) if f.name == "arrival_rates"
                                 else list(getattr(proc, f.name)) if isinstance(getattr(proc, f.name), tuple)
                                 else getattr(proc, f.name))
                        for f in fields(ParkingProcess)},
        },
    }
    if days > 1:
        doc["parking"]["days"] = {f.name: getattr(DayVariation(), f.name) for f in fields(DayVariation)}
    return doc


# --------------------------------------------------------------------------------------------- validation
def validate_parking(d, ctx) -> dict:
    """Check the ``parking`` section of a world file; return it with arrays and a :class:`ParkingProcess`."""
    where = "parking"
    schema.check_keys(d, {"rows", "entrance", "connector", "lanes", "places", "doors", "session_duration",
                          "speed_range", "pedestrians", "driving_car_probability", "process", "days"}, ctx, where,
                      required=("rows", "entrance", "connector", "lanes", "places"))
    spots, names = [], []
    if not isinstance(d["rows"], list) or not d["rows"]:
        raise ctx.err("rows must be a non-empty list", d, "parking.rows")
    for i, r in enumerate(d["rows"]):
        w = f"parking.rows[{i}]"
        schema.check_keys(r, {"name", "origin", "count", "pitch", "depth"}, ctx, w,
                          required=("name", "origin", "count"))
        o = schema.points([r["origin"]], ctx, r, w + ".origin", 1)[0]
        cnt = r["count"]
        if isinstance(cnt, bool) or not isinstance(cnt, int) or cnt < 1:
            raise ctx.err(f"count must be a positive integer, got {cnt!r}", r, w + ".count")
        pitch = schema.number(r.get("pitch", 2.5), ctx, r, w + ".pitch", positive=True)
        depth = schema.number(r.get("depth", 5.0), ctx, r, w + ".depth", positive=True)
        for k in range(cnt):
            x0 = o[0] + k * pitch
            spots.append([x0, o[1], x0 + pitch, o[1] + depth])
            names.append(f"{r['name']}{k + 1:02d}")
    lanes = []
    if not isinstance(d["lanes"], list) or not d["lanes"]:
        raise ctx.err("lanes must be a non-empty list of [[x, y], [x, y]] centrelines", d, "parking.lanes")
    for i, ln in enumerate(d["lanes"]):
        pts = schema.points(ln, ctx, d, f"parking.lanes[{i}]", 2)
        if len(pts) != 2 or abs(pts[0, 1] - pts[1, 1]) > 1e-9:
            raise ctx.err("a lane is a straight east-west centreline [[x0, y], [x1, y]]", d,
                          f"parking.lanes[{i}]")
        lanes.append(pts)
    conn = schema.points(d["connector"], ctx, d, "parking.connector", 2)
    if len(conn) != 2 or abs(conn[0, 0] - conn[1, 0]) > 1e-9:
        raise ctx.err("the connector is a straight north-south centreline [[x, y0], [x, y1]]", d,
                      "parking.connector")
    pd = d.get("process") or {}
    schema.check_keys(pd, {f.name for f in fields(ParkingProcess)}, ctx, "parking.process")
    kw = {}
    for k, v in pd.items():
        if k == "__line__":
            continue
        f = f"parking.process.{k}"
        if k == "arrival_rates":
            pts = schema.points(v, ctx, pd, f, 1)
            if np.any(np.diff(pts[:, 0]) <= 0) or np.any(pts[:, 1] < 0):
                raise ctx.err("arrival_rates are [hour, cars/h] steps with increasing hours and rates >= 0",
                              pd, f)
            kw[k] = tuple(map(tuple, pts.tolist()))
        elif k in ("width", "length"):
            pts = schema.points([v], ctx, pd, f, 1)[0]
            if not 0 < pts[0] <= pts[1]:
                raise ctx.err(f"{k} is [min, max] with 0 < min <= max", pd, f)
            kw[k] = (float(pts[0]), float(pts[1]))
        else:
            kw[k] = schema.number(v, ctx, pd, f, nonneg=True)
    proc = ParkingProcess(**kw)
    for k in ("night_fraction", "commuter_before_10", "commuter_after_10"):
        schema.number(getattr(proc, k), ctx, pd, f"parking.process.{k}", lo=0.0, hi=1.0)
    dv = d.get("days") or {}
    schema.check_keys(dv, {f.name for f in fields(DayVariation)}, ctx, "parking.days")
    vkw = {}
    for k, v in dv.items():
        if k == "__line__":
            continue
        if k == "regulars":
            vkw[k] = schema.integer(v, ctx, dv, "parking.days.regulars", lo=0, hi=len(spots))
        elif k == "regular_arrival_mean":
            vkw[k] = schema.number(v, ctx, dv, f"parking.days.{k}", lo=0.0, hi=24.0)
        else:
            vkw[k] = schema.number(v, ctx, dv, f"parking.days.{k}", nonneg=True)
    variation = DayVariation(**vkw)
    sr = schema.points([d.get("speed_range", [0.6, 0.9])], ctx, d, "parking.speed_range", 1)[0]
    if not 0 < sr[0] <= sr[1]:
        raise ctx.err("speed_range is [min, max] [m/s] with 0 < min <= max", d, "parking.speed_range")
    pr = d.get("pedestrians", [2, 4])
    if (not isinstance(pr, list) or len(pr) != 2 or not all(isinstance(v, int) and v >= 0 for v in pr)
            or pr[0] > pr[1]):
        raise ctx.err("pedestrians is [min, max] (integers)", d, "parking.pedestrians")
    return {
        "spots": np.array(spots, dtype=np.float64),  # (S, 4) xmin ymin xmax ymax
        "spot_names": names,
        "entrance": schema.points([d["entrance"]], ctx, d, "parking.entrance", 1)[0],
        "connector": conn,
        "lanes": lanes,
        "places": schema.points(d["places"], ctx, d, "parking.places", 1),
        "doors": schema.points(d.get("doors", [d["entrance"]]), ctx, d, "parking.doors", 1),
        "session_duration": schema.number(d.get("session_duration", 180.0), ctx, d,
                                          "parking.session_duration", positive=True),
        "speed_range": (float(sr[0]), float(sr[1])),
        "pedestrians": (int(pr[0]), int(pr[1])),
        "driving_car_probability": schema.number(d.get("driving_car_probability", 0.5), ctx, d,
                                                 "parking.driving_car_probability", lo=0.0, hi=1.0),
        "process": proc,
        "days": variation,
    }


# --------------------------------------------------------------------------------------------- process
def _arrival_times(rates, rng: np.random.Generator) -> np.ndarray:
    """Arrival times [h] in [0, 24) of a Poisson process with piecewise-constant rate (thinning-free:
    a Poisson count per step, uniform times inside it)."""
    out = []
    steps = list(rates) + [(24.0, 0.0)]
    for (h0, lam), (h1, _) in zip(steps[:-1], steps[1:]):
        h1 = min(h1, 24.0)
        if h1 <= h0 or lam <= 0:
            continue
        k = rng.poisson(lam * (h1 - h0))
        out.append(np.sort(h0 + (h1 - h0) * rng.random(k)))
    return np.concatenate(out) if out else np.zeros(0)


def simulate_occupancy(spots: np.ndarray, entrance, proc: ParkingProcess, rng: np.random.Generator,
                       regulars=(), regular_arrival=(8.2, 0.3)):
    """One day of cars: which spot, when, and how each is parked.

    Parameters
    ----------
    spots : (S, 4) float64
        Spot rectangles ``(xmin, ymin, xmax, ymax)`` [m].
    entrance : (2,) float
        Where cars enter [m]; nearer spots are preferred.
    proc : ParkingProcess
    rng : numpy.random.Generator
    regulars : list of dict, optional
        Cars that come today to their own spot (``spot``, ``size`` from :func:`regular_cars`): each arrives
        at ``N(*regular_arrival)`` hours and leaves as a commuter; nobody else parks there that day.

    Returns
    -------
    list of dict
        One per parked car: ``spot`` (index), ``t0``, ``t1`` [s since midnight, present in [t0, t1)],
        ``center`` [m], ``yaw`` [rad], ``size`` (length, width) [m].
    """
    n = len(spots)
    centre = 0.5 * (spots[:, :2] + spots[:, 2:])
    dist = np.hypot(centre[:, 0] - entrance[0], centre[:, 1] - entrance[1])
    pref = np.exp(-(dist - dist.min()) / max(proc.entrance_scale, 1e-6))
    free_at = np.zeros(n)  # hour at which each spot becomes free
    cars = []

    def leave_commuter(t):
        return max(proc.leave_min + 0.5 * rng.random(), rng.normal(proc.leave_mean, proc.leave_sd), t + 0.5)

    def park(spot, t0, t1, size=None):
        sx0, sy0, sx1, sy1 = spots[spot]
        along_y = (sy1 - sy0) >= (sx1 - sx0)
        sw, sd = (sx1 - sx0, sy1 - sy0) if along_y else (sy1 - sy0, sx1 - sx0)
        if size is None:
            w = rng.uniform(*proc.width)
            ln = rng.uniform(*proc.length)
        else:
            ln, w = size
        lat_max = max(0.0, min(proc.lateral_jitter, 0.5 * (sw - w) - 0.1))
        lon_max = max(0.0, min(proc.longitudinal_jitter, 0.5 * (sd - ln) + 0.1))
        lat = rng.uniform(-lat_max, lat_max)
        lon = rng.uniform(-lon_max, lon_max)
        dyaw = math.radians(np.clip(rng.normal(0.0, proc.heading_jitter_deg / 2.0),
                                    -proc.heading_jitter_deg, proc.heading_jitter_deg))
        base = math.pi / 2 if along_y else 0.0
        if rng.random() < 0.5:
            base += math.pi  # nose in or backed in
        c = centre[spot] + (np.array([lat, lon]) if along_y else np.array([lon, lat]))
        free_at[spot] = t1
        cars.append({"spot": int(spot), "t0": float(3600.0 * t0), "t1": float(3600.0 * t1),
                     "center": [float(c[0]), float(c[1])],
                     "yaw": float(math.atan2(math.sin(base + dyaw), math.cos(base + dyaw))),
                     "size": [float(ln), float(w)]})

    reserved = np.zeros(n, dtype=bool)
    for r in regulars:
        t0 = float(np.clip(rng.normal(*regular_arrival), 5.0, 12.0))
        park(r["spot"], t0, min(leave_commuter(t0), 24.0), size=r["size"])
        free_at[r["spot"]] = np.inf
        reserved[r["spot"]] = True
    # overnight cars: half leave in the morning, half stay the day
    night = np.nonzero((rng.random(n) < proc.night_fraction) & ~reserved)[0]
    for s in night:
        t1 = rng.uniform(7.0, 10.0) if rng.random() < 0.5 else leave_commuter(10.0)
        park(s, 0.0, min(t1, 24.0))
    for t in _arrival_times(proc.arrival_rates, rng):
        free = np.nonzero(free_at <= t)[0]
        if free.size == 0:
            continue  # lot full: the driver goes elsewhere
        w = pref[free] / pref[free].sum()
        s = free[rng.choice(free.size, p=w)]
        commuter = rng.random() < (proc.commuter_before_10 if t < 10.0 else proc.commuter_after_10)
        if commuter:
            t1 = leave_commuter(t)
        else:
            t1 = t + max(proc.visit_min, rng.lognormal(math.log(proc.visit_median), proc.visit_sigma))
        park(s, t, min(t1, 24.0))
    cars.sort(key=lambda c: (c["t0"], c["spot"]))
    return cars


# --------------------------------------------------------------------------------------------- routes
def lane_tour(park: dict, target_length: float, rng: np.random.Generator) -> np.ndarray:
    """A route [m] from one fixed place to another through lanes, about ``target_length`` [m] long.

    Each leg drives from the connector along a lane (with a lateral offset of up to 0.4 m) and turns
    back; the last leg turns where the length is reached.
    """
    places = park["places"]
    cx = float(park["connector"][0, 0])
    lanes = park["lanes"]
    start = places[rng.integers(len(places))]
    end = places[rng.integers(len(places))]
    pts = [np.array(start, dtype=float)]
    length = 0.0

    def go(p):
        nonlocal length
        length += float(np.hypot(*(p - pts[-1])))
        pts.append(np.asarray(p, dtype=float))

    order = []
    while True:
        if not order:
            order = list(rng.permutation(len(lanes)))
        k = order.pop()
        y = float(lanes[k][0, 1]) + rng.uniform(-0.4, 0.4)
        x0, x1 = float(lanes[k][0, 0]), float(lanes[k][1, 0])
        go(np.array([cx, y]))
        back = abs(y - end[1]) + abs(cx - end[0])
        remaining = target_length - length - back
        full = 2.0 * (x1 - x0)
        if remaining <= full:
            xt = x0 + max(4.0, 0.5 * remaining)
            go(np.array([min(xt, x1), y]))
            go(np.array([cx, y]))
            break
        go(np.array([x1, y]))
        go(np.array([cx, y]))
    go(np.array(end, dtype=float))
    return np.array(pts)


def _walk_path(a, b, park, lane_y_of) -> list:
    """Waypoints of a walk from ``a`` to ``b`` along the connector and lanes (no cutting through cars)."""
    cx = float(park["connector"][0, 0]) - 1.5
    ya = lane_y_of(a)
    yb = lane_y_of(b)
    pts = [a]
    if abs(a[0] - cx) > 0.5:
        pts.append(np.array([a[0], ya]))
        if abs(ya - yb) > 0.5:
            pts.append(np.array([cx, ya]))
    if abs(ya - yb) > 0.5 or abs(a[0] - cx) <= 0.5:
        pts.append(np.array([cx, yb]))
    pts.append(np.array([b[0], yb]))
    pts.append(b)
    out = [pts[0]]
    for p in pts[1:]:
        if np.hypot(*(p - out[-1])) > 1e-6:
            out.append(p)
    return out


def session_dynamics(park: dict, cars_now: list, t_start: float, duration: float,
                     rng: np.random.Generator, tag: str) -> list:
    """Dynamic objects of one session: pedestrians and possibly a car driving in (world-file documents)."""
    lanes_y = np.array([float(l[0, 1]) for l in park["lanes"]])
    spots = park["spots"]

    def lane_y_of(p):
        return float(lanes_y[np.argmin(np.abs(lanes_y - p[1]))]) + 1.2

    out = []
    lo, hi = park["pedestrians"]
    for i in range(int(rng.integers(lo, hi + 1))):
        door = park["doors"][rng.integers(len(park["doors"]))]
        if cars_now and rng.random() < 0.8:
            car = cars_now[rng.integers(len(cars_now))]
            sp = spots[car["spot"]]
            cxs = 0.5 * (sp[0] + sp[2])
            ly = lanes_y[np.argmin(np.abs(lanes_y - 0.5 * (sp[1] + sp[3])))]
            side = sp[3] if ly > sp[3] else sp[1]
            target = np.array([cxs + 1.35, side])
        else:
            target = np.array([rng.uniform(8.0, 35.0), lane_y_of([0.0, rng.uniform(0, 46)])])
        a, b = (np.asarray(door, float), target) if rng.random() < 0.5 else (target, np.asarray(door, float))
        pts = _walk_path(a, b, park, lane_y_of)
        speed = rng.uniform(1.0, 1.5)
        t = t_start + rng.uniform(0.0, 0.7 * duration)
        path = [[t, float(pts[0][0]), float(pts[0][1])]]
        for p, q in zip(pts[:-1], pts[1:]):
            t += max(float(np.hypot(*(q - p))) / speed, 1e-3)
            path.append([t, float(q[0]), float(q[1])])
        out.append({"name": f"{tag}-walker-{i + 1}", "circle": {"radius": 0.2}, "path": path})
    if rng.random() < park["driving_car_probability"]:
        k = int(rng.integers(len(park["lanes"])))
        y = float(park["lanes"][k][0, 1]) - 1.0
        x0 = float(park["connector"][0, 0]) + 0.8
        ent = park["entrance"]
        pts = [np.array([ent[0] + 0.8, ent[1] - 0.3]), np.array([x0, y]),
               np.array([float(park["lanes"][k][1, 0]), y])]
        speed = rng.uniform(1.5, 3.0)
        t = t_start + rng.uniform(0.0, 0.6 * duration)
        path = [[t, float(pts[0][0]), float(pts[0][1])]]
        for p, q in zip(pts[:-1], pts[1:]):
            t += float(np.hypot(*(q - p))) / speed
            path.append([t, float(q[0]), float(q[1])])
        out.append({"name": f"{tag}-car", "rectangle": {"size": [4.5, 1.8]}, "path": path})
    return out

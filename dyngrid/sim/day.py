"""Run the sessions of a world and write their logs, ground-truth maps and the day's manifest.

Output directory layout::

    static.yaml / static.pgm            the empty place (static objects only)
    <session>.log                       CARMEN log: ODOM, TRUEPOS (world frame), FLASER (odometry pose)
    <session>.yaml / <session>.pgm      ground-truth map of the session (0.1 m, from the geometry)
    <session>.labels.npy                int8 (scans, beams): what produced each reading
                                        (0 no return, 1 static, 2 semi-static, 3 dynamic, 4 dropout, 5 spurious)
    manifest.json                       sessions, hours, files, parked cars, per-spot occupancy, polygons, seed

Manifest keys: ``seed``, ``simulator_version``, ``epoch`` (ipc time of midnight), ``bounds``, ``resolution``,
``laser``, ``odometry``, ``static_objects`` (name, kind, polygons / segments / circles), and per session
(``sessions[i]``): ``name``, ``start`` ("HH:MM"), ``start_s``, ``timestamp0``, ``duration_s``, ``scans``,
``speed_mps``, ``log`` / ``map`` / ``labels`` file names, ``parked_cars``, ``occupied_spots`` (indices),
``semi_static_present`` / ``semi_static_names``, ``dynamic_objects``, ``beam_labels`` (counts),
``endpoints_on_occupied`` and ``endpoints_within_one_cell`` (fraction of static / semi-static end points,
from the true pose and the noisy ranges, in an occupied cell of the session map, or within one cell of one),
``odometry`` (distance driven, end-point dead-reckoning error), ``route`` (waypoints).  Parking worlds add
``spots`` (``names``, ``polygons``, ``occupancy`` sessions × spots 0/1, ``occupied_fraction`` per spot),
``entrance``, ``lanes`` and ``connector`` (polygons kept 0.5 m clear of the rows) and ``cars`` (spot, t0, t1,
centre, yaw, size of every parked car of the day).  :func:`dyngrid.sim.raster.manifest_regions` turns the
polygons into cell masks on the maps' grid.

Randomness: every stream is ``numpy.random.default_rng([seed, stream, session])``, so a session does not
depend on how many sessions are generated (a reduced day is a prefix of the full one), and the same seed
gives byte-identical files.

**Several days** (:func:`simulate_days`, ``dyngrid simulate … --days N``): the same directory holds every
day's sessions, named ``dDD_<session>`` (``d01_s01_0700`` …), with one manifest in the same format.  Each
session adds ``day`` (1-based), ``date`` (``YYYY-MM-DD``), ``weekday`` (``Mon`` … ``Sun``) and ``t_abs_s``
(seconds since midnight of the first day; ``start_s`` and ``hour`` stay the time of day, ``timestamp0`` is the
absolute ipc time); the manifest adds ``days`` (one entry per day: ``day``, ``date``, ``weekday``, ``epoch``,
``sessions``, and for parking worlds ``arrival_shift_h``, ``volume``, ``regulars``, ``cars``) and
``start_date``; parked ``cars`` carry their ``day`` (their ``t0``/``t1`` are times of that day), and
``parking_regulars`` lists the regulars' spots.  The streams of day ``d`` are
``default_rng([seed, stream, session, d])``, so day ``d`` does not depend on how many days are simulated.
"""

from __future__ import annotations

import datetime
import json
from dataclasses import asdict, dataclass, replace
from pathlib import Path

import numpy as np

from dyngrid.geometry import ominus, oplus, wrap_angle

SIM_VERSION = "1.0"
#: ipc_timestamp of midnight of the simulated day (2026-06-01 00:00:00 UTC) [s].
EPOCH = 1780272000.0

#: The lane polygons of the manifest keep this far [m] from the spot rows: parked cars may overhang their
#: spot by up to ~0.2 m, so the lane polygons hold only cells no parked car ever covers.
LANE_MARGIN = 0.5

STREAM_PROCESS, STREAM_ROUTE, STREAM_PEOPLE, STREAM_LASER, STREAM_ODOM, STREAM_DAYS = 0, 1, 2, 3, 4, 5
WEEKDAY_NAMES = ("Mon", "Tue", "Wed", "Thu", "Fri", "Sat", "Sun")
#: At most this many days per simulated directory (a year).
MAX_DAYS = 366


def _rng(seed: int, stream: int, k: int = 0, day: int | None = None) -> np.random.Generator:
    key = [int(seed), stream, k] if day is None else [int(seed), stream, k, int(day)]
    return np.random.default_rng(key)


def day_epoch(date: datetime.date) -> float:
    """ipc timestamp [s] of midnight (UTC) of ``date``."""
    return float(datetime.datetime(date.year, date.month, date.day, tzinfo=datetime.timezone.utc).timestamp())


def hhmm(t: float) -> str:
    """``"HH:MM"`` of ``t`` [s since midnight]."""
    m = int(round(t / 60.0))
    return f"{m // 60:02d}:{m % 60:02d}"


@dataclass
class SessionResult:
    """Everything simulated for one session (times absolute, poses in the world / odometry frames)."""

    name: str
    start: float  # [s since midnight]
    timestamps: np.ndarray  # (N,) ipc timestamps [s]
    true_pose: np.ndarray  # (N, 3) world frame
    odom: np.ndarray  # (N, 3) odometry frame
    tv: np.ndarray
    rv: np.ndarray
    ranges: np.ndarray  # (N, B) noisy [m]
    exact: np.ndarray  # (N, B) exact [m]
    labels: np.ndarray  # (N, B) int8
    hit_ids: np.ndarray  # (N, B) int32
    speed: float
    route: np.ndarray


# --------------------------------------------------------------------------------------------- populate
def populate(world, seed: int, day: int | None = None, weekday: int = 0, info: dict | None = None):
    """Fill a world with the day's cars, pedestrians and routes when it has a ``parking`` section.

    Returns the new world and the list of parked cars (dicts, see
    :func:`dyngrid.sim.parking.simulate_occupancy`); worlds without ``parking`` come back unchanged.
    ``day`` (1-based) and ``weekday`` (0 = Monday): one day of several, with the day-to-day variation of
    :class:`dyngrid.sim.parking.DayVariation` (``None``: the single day); ``info`` (a dict) receives that
    day's ``arrival_shift_h``, ``volume`` and ``regulars`` (spots).
    """
    from dyngrid.sim.parking import day_process, lane_tour, regular_cars, session_dynamics, simulate_occupancy
    from dyngrid.sim.world import DynamicObject, SemiStaticObject, Shape, rectangle_polygon

    park = world.parking
    if park is None:
        return world, []
    if day is None:
        cars = simulate_occupancy(park["spots"], park["entrance"], park["process"], _rng(seed, STREAM_PROCESS))
    else:
        var = park["days"]
        proc, come, shift, vol = day_process(park["process"], var, weekday, _rng(seed, STREAM_DAYS, 0, day))
        regs = regular_cars(park["spots"], var.regulars, park["process"], _rng(seed, STREAM_DAYS)) if come else []
        cars = simulate_occupancy(park["spots"], park["entrance"], proc, _rng(seed, STREAM_PROCESS, 0, day), regs,
                                  (var.regular_arrival_mean, var.regular_arrival_sd))
        if info is not None:
            info.update(arrival_shift_h=round(shift, 4), volume=round(vol, 4),
                        regulars=[r["spot"] for r in regs])
    semi = list(world.semi_static)
    for i, c in enumerate(cars):
        poly = rectangle_polygon(c["center"], c["size"], c["yaw"])
        c["name"] = f"car-{i + 1:04d}"
        semi.append(SemiStaticObject(c["name"], Shape(polygons=(poly,)), "rectangle",
                                     np.array([[c["t0"], c["t1"]]])))
    dyn = list(world.dynamic)
    sessions = []
    dur = park["session_duration"]
    for k, s in enumerate(world.sessions):
        now = [c for c in cars if c["t0"] <= s.start < c["t1"]]
        for d in session_dynamics(park, now, s.start, dur, _rng(seed, STREAM_PEOPLE, k, day), s.name):
            kind = "circle" if "circle" in d else "rectangle"
            dyn.append(DynamicObject(d["name"], kind, d.get("circle", {}).get("radius", 0.0),
                                     tuple(d.get("rectangle", {}).get("size", (0.0, 0.0))),
                                     np.array(d["path"], dtype=float)))
        if s.route is None:
            rr = _rng(seed, STREAM_ROUTE, k, day)
            speed = s.speed or float(rr.uniform(*park["speed_range"]))
            # leave ~15% of the time for turning in place
            route = lane_tour(park, 0.85 * speed * dur, rr)
            s = replace(s, route=route, speed=speed)
        sessions.append(s)
    return replace(world, semi_static=semi, dynamic=dyn, sessions=sessions), cars


# --------------------------------------------------------------------------------------------- session
def simulate_session(world, k: int, seed: int, day: int | None = None, epoch: float = EPOCH) -> SessionResult:
    """Simulate session ``k`` of a (populated) world: trajectory, odometry and laser (``day``: its random
    streams are those of that day of several; ``epoch``: ipc time of the day's midnight)."""
    from dyngrid.sim.render import render, session_scene
    from dyngrid.sim.robot import corrupt_ranges, follow_route, simulate_odometry

    s = world.sessions[k]
    route = s.route if s.route is not None else world.robot.route
    speed = s.speed or world.robot.speed
    check_route(world, k, route)
    t_rel, poses, tv, rv = follow_route(route, speed, world.robot.turn_rate, world.laser.rate_hz)
    t_day = s.start + t_rel
    laser = world.laser
    offset = np.array([laser.offset, 0.0, 0.0])
    lposes = oplus(poses, offset[None, :])
    scene = session_scene(world, s.start, t_day)
    exact, ids = render(lposes, laser.angles, scene, laser.max_range)
    cat = world.category_of_ids()
    if cat.size == 0:  # a world without objects: every beam is a no-return
        hit_cat = np.full(ids.shape, -1, dtype=np.int8)
    else:
        hit_cat = np.where(ids >= 0, cat[np.maximum(ids, 0)], -1).astype(np.int8)
    ranges, labels = corrupt_ranges(exact, hit_cat, laser, _rng(seed, STREAM_LASER, k, day))
    odom = simulate_odometry(poses, world.odometry, _rng(seed, STREAM_ODOM, k, day))
    return SessionResult(s.name, s.start, epoch + t_day, poses, odom, tv, rv, ranges, exact, labels, ids,
                         speed, np.asarray(route, dtype=float))


def check_route(world, k: int, route, clearance: float = 0.05):
    """Raise :class:`InputError` if the route of session ``k`` runs into a static or present semi-static
    object: each leg, and two copies of it shifted ``clearance`` [m] sideways, is cast as a ray with the
    renderer (dynamic objects are ignored: they move out of the way)."""
    from dyngrid.errors import InputError
    from dyngrid.sim.render import fixed_scene, render, session_scene

    s = world.sessions[k]
    route = np.asarray(route, dtype=float)
    full = session_scene(world, s.start, np.zeros(0))
    scene = fixed_scene(full.segs, full.circles, 3)
    ids_of = np.concatenate([full.seg_ids, full.circle_ids])
    objs = world.objects()
    for j in range(len(route) - 1):
        a, b = route[j], route[j + 1]
        length = float(np.hypot(*(b - a)))
        if length < 1e-9:
            continue
        th = float(np.arctan2(b[1] - a[1], b[0] - a[0]))
        nrm = np.array([-np.sin(th), np.cos(th)]) * clearance
        poses = np.array([[*(a + o), th] for o in (0.0 * nrm, nrm, -nrm)])
        _, ids = render(poses, np.zeros(1), scene, length)
        hit = np.nonzero(ids[:, 0] >= 0)[0]
        if hit.size:
            name = objs[int(ids_of[ids[hit[0], 0]])].name
            raise InputError(f"session {s.name}: the route leg from {a.round(3).tolist()} to "
                             f"{b.round(3).tolist()} runs into {name!r}", world.source,
                             field=f"sessions[{k}].route" if s.route is not None else "robot.route")


def write_session_log(path, res: SessionResult, laser, comment: str = ""):
    """Write a session as a CARMEN log with :class:`dyngrid.io.carmen.CarmenWriter`.

    Per scan: ``ODOM`` (odometry pose and velocities), ``TRUEPOS`` (world-frame true pose) and ``FLASER``
    whose ``x y theta`` is the odometry pose of the laser (robot odometry ⊕ mounting offset, CARMEN's
    convention) and ``odom_*`` the robot odometry.
    """
    from dyngrid.io.carmen import CarmenWriter

    offset = np.array([laser.offset, 0.0, 0.0])
    lodom = oplus(res.odom, offset[None, :])
    with CarmenWriter(path, hostname="dyngrid-sim", t0=float(res.timestamps[0])) as w:
        w.header()
        if comment:
            w.comment(comment)
        t0 = float(res.timestamps[0])
        w.param("robot_frontlaser_offset", repr(float(laser.offset)), t0)
        w.param("robot_front_laser_max", repr(float(laser.max_range)), t0)
        w.param("laser_front_laser_fov", repr(float(laser.fov_deg)), t0)
        w.param("laser_front_laser_resolution", repr(float(laser.fov_deg / laser.beams)), t0)
        for i in range(len(res.timestamps)):
            t = float(res.timestamps[i])
            w.odom(res.odom[i], float(res.tv[i]), float(res.rv[i]), t)
            w.truepos(res.true_pose[i], res.odom[i], t)
            w.flaser(res.ranges[i], lodom[i], res.odom[i], t)


def endpoint_fraction(ranges, poses, angles, gridmap, mask=None, slack_cells: int = 0) -> float:
    """Fraction of beam end points (from laser ``poses``) that fall on occupied cells of ``gridmap``.

    ``mask`` (N, B) selects the beams counted; ``slack_cells`` > 0 also accepts an occupied cell within that
    Chebyshev distance.
    """
    r = np.asarray(ranges, dtype=float)
    a = poses[:, 2:3] + np.asarray(angles)[None, :]
    x = poses[:, 0:1] + r * np.cos(a)
    y = poses[:, 1:2] + r * np.sin(a)
    if mask is None:
        mask = np.ones(r.shape, dtype=bool)
    ix, iy = gridmap.world_to_cell(np.stack([x[mask], y[mask]], axis=-1))
    if ix.size == 0:
        return float("nan")
    occ = gridmap.occupied_mask()
    if slack_cells > 0:
        from scipy.ndimage import binary_dilation

        occ = binary_dilation(occ, iterations=slack_cells, structure=np.ones((3, 3), bool))
    inb = gridmap.in_bounds(ix, iy)
    hit = np.zeros(ix.size, dtype=bool)
    hit[inb] = occ[iy[inb], ix[inb]]
    return float(hit.mean())


def _odometry_drift(res: SessionResult) -> dict:
    """End-point dead-reckoning error: odometry aligned to the true start pose, compared at the end."""
    aligned_end = oplus(res.true_pose[0], ominus(res.odom[0], res.odom[-1]))
    err = ominus(res.true_pose[-1], aligned_end)
    dist = float(np.sum(np.hypot(*np.diff(res.true_pose[:, :2], axis=0).T)))
    return {"distance_m": round(dist, 3), "end_error_m": round(float(np.hypot(err[0], err[1])), 3),
            "end_error_deg": round(float(abs(np.degrees(wrap_angle(err[2])))), 3)}


def _rect_poly(r):
    return [[r[0], r[1]], [r[2], r[1]], [r[2], r[3]], [r[0], r[3]]]


def _r(v, nd=4):
    return np.round(np.asarray(v, dtype=float), nd).tolist()


# --------------------------------------------------------------------------------------------- the day
def simulate_day(world, out_dir, seed: int = 0, progress=None) -> dict:
    """Simulate every session of ``world`` and write the outputs into ``out_dir``; return the manifest.

    Parameters
    ----------
    world : World
        From :func:`dyngrid.sim.world.load_world` or :func:`dyngrid.sim.world.world_from_dict`.
    out_dir : str or Path
        Created if missing; existing files of the same names are overwritten.
    seed : int
        Seed of every random stream.
    progress : callable, optional
        Called with one line of text per finished session.
    """
    from dyngrid.io.mapserver import save_map
    from dyngrid.io.outputs import write_text
    from dyngrid.sim.raster import world_map

    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    world, cars = populate(world, seed)
    static_map = world_map(world, None)
    save_map(static_map, out / "static.yaml")
    sessions, occupancy = _simulate_sessions(world, cars, out, seed, progress=progress)
    manifest = _manifest(world, sessions, occupancy, cars, seed)
    write_text(out / "manifest.json", json.dumps(manifest, indent=1) + "\n")  # last: a day with a manifest is whole
    return manifest


def simulate_days(world, out_dir, days: int, seed: int = 0, progress=None) -> dict:
    """Simulate ``days`` consecutive days of ``world`` from ``world.start_date`` into one directory; return the
    manifest (layout and keys in the module docstring).

    Every day runs the world's sessions at the same hours, with per-day ``present`` schedules resolved for its
    date (:meth:`dyngrid.sim.world.World.on_date`) and, in parking worlds, the day's own arrival process
    (:class:`dyngrid.sim.parking.DayVariation`).  ``days = 1`` is :func:`simulate_day` (the same files).
    """
    from dyngrid.errors import OptionError
    from dyngrid.io.mapserver import save_map
    from dyngrid.io.outputs import write_text
    from dyngrid.sim.raster import world_map

    if isinstance(days, bool) or not isinstance(days, int) or not 1 <= days <= MAX_DAYS:
        raise OptionError(f"--days must be an integer from 1 to {MAX_DAYS}, got {days!r}")
    if days == 1:
        return simulate_day(world.on_date(world.start_date), out_dir, seed=seed, progress=progress)
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    width = max(2, len(str(days)))
    sessions, occupancy, cars, day_entries = [], [], [], []
    for d in range(1, days + 1):
        date = world.start_date + datetime.timedelta(days=d - 1)
        wd = date.weekday()
        info: dict = {}
        w, day_cars = populate(world.on_date(date), seed, day=d, weekday=wd, info=info)
        if d == 1:
            save_map(world_map(w, None), out / "static.yaml")
        prefix = f"d{d:0{width}d}_"
        extra = {"day": d, "date": date.isoformat(), "weekday": WEEKDAY_NAMES[wd]}
        ss, occ = _simulate_sessions(w, day_cars, out, seed, progress=progress, day=d, epoch=day_epoch(date),
                                     prefix=prefix, extra=extra, index0=len(sessions))
        sessions += ss
        occupancy += occ
        for c in day_cars:
            c["name"] = prefix + c["name"]
            c["day"] = d
        cars += day_cars
        day_entries.append({**extra, "epoch": day_epoch(date), "sessions": [e["name"] for e in ss],
                            **({**info, "cars": len(day_cars)} if w.parking is not None else {})})
    manifest = _manifest(world, sessions, occupancy, cars, seed, epoch=day_epoch(world.start_date))
    manifest["start_date"] = world.start_date.isoformat()
    manifest["days"] = day_entries
    if world.parking is not None:
        from dyngrid.sim.parking import regular_cars

        var = world.parking["days"]
        manifest["parking_regulars"] = [r["spot"] for r in regular_cars(world.parking["spots"], var.regulars,
                                                                        world.parking["process"],
                                                                        _rng(seed, STREAM_DAYS))]
    write_text(out / "manifest.json", json.dumps(manifest, indent=1) + "\n")  # last: a run with a manifest is whole
    return manifest


def _simulate_sessions(world, cars, out: Path, seed: int, progress=None, day: int | None = None,
                       epoch: float = EPOCH, prefix: str = "", extra: dict | None = None, index0: int = 0):
    """Simulate and write every session of a populated world; return the manifest entries and the per-session
    spot occupancy (files and entries are named ``prefix + session name``; ``extra`` keys are added to each
    entry, ``t_abs_s`` with them: the start in seconds since midnight of ``epoch``'s first day)."""
    from dyngrid.io.mapserver import save_map
    from dyngrid.io.outputs import atomic_open
    from dyngrid.sim.raster import world_map
    from dyngrid.sim.robot import HIT_SEMI_STATIC, HIT_STATIC

    laser = world.laser
    park = world.parking
    n_spots = 0 if park is None else len(park["spots"])
    sessions = []
    occupancy = []
    for k, s in enumerate(world.sessions):
        res = simulate_session(world, k, seed, day=day, epoch=epoch)
        gmap = world_map(world, s.start)
        base = prefix + s.name
        save_map(gmap, out / f"{base}.yaml")
        when = f"at {hhmm(s.start)}" if extra is None else f"on {extra['date']} at {hhmm(s.start)}"
        write_session_log(out / f"{base}.log", res, laser,
                          comment=f"dyngrid simulator {SIM_VERSION}: world {world.name}, session {base} "
                                  f"{when}, seed {seed}")
        with atomic_open(out / f"{base}.labels.npy", "wb") as fh:
            np.save(fh, res.labels)
        lposes = oplus(res.true_pose, np.array([laser.offset, 0.0, 0.0])[None, :])
        structural = (res.labels == HIT_STATIC) | (res.labels == HIT_SEMI_STATIC)
        frac = endpoint_fraction(res.ranges, lposes, laser.angles, gmap, structural)
        frac1 = endpoint_fraction(res.ranges, lposes, laser.angles, gmap, structural, slack_cells=1)
        present = [c for c in cars if c["t0"] <= s.start < c["t1"]]
        occ = np.zeros(n_spots, dtype=bool)
        for c in present:
            occ[c["spot"]] = True
        occupancy.append(occ)
        dyn_names = [o.name for o in world.dynamic
                     if o.path[0, 0] < s.start + res.timestamps[-1] - res.timestamps[0] + 1.0
                     and o.path[-1, 0] >= s.start]
        counts = np.bincount(res.labels.ravel(), minlength=6)
        entry = {
            "index": index0 + k, "name": base, "start": hhmm(s.start), "start_s": s.start,
            "hour": round(s.start / 3600.0, 4),
            "timestamp0": float(res.timestamps[0]), "duration_s": round(float(res.timestamps[-1]
                                                                              - res.timestamps[0]), 3),
            "scans": int(len(res.timestamps)), "speed_mps": round(float(res.speed), 4),
            "log": f"{base}.log", "map": f"{base}.yaml", "labels": f"{base}.labels.npy",
            "parked_cars": len(present), "semi_static_present": int(world.semi_static_present(s.start).sum()),
            "semi_static_names": [] if park is not None else
            [o.name for o, p in zip(world.semi_static, world.semi_static_present(s.start)) if p],
            "dynamic_objects": dyn_names,
            "occupied_spots": [int(v) for v in np.nonzero(occ)[0]],
            "beam_labels": {n: int(c) for n, c in zip(("no_return", "static", "semi_static", "dynamic",
                                                       "dropout", "spurious"), counts)},
            "endpoints_on_occupied": round(frac, 5),
            "endpoints_within_one_cell": round(frac1, 5),
            "odometry": _odometry_drift(res),
            "route": _r(res.route, 3),
        }
        if extra is not None:
            entry.update(extra)
            entry["t_abs_s"] = (extra["day"] - 1) * 86400.0 + s.start
        sessions.append(entry)
        if progress is not None:
            what = (f"{len(present)} parked cars" if park is not None
                    else f"{entry['semi_static_present']} semi-static objects")
            progress(f"{base} {hhmm(s.start)}: {entry['scans']} scans, {entry['odometry']['distance_m']:.0f} m, "
                     f"{what}, end points on occupied cells {frac:.3f}")
    return sessions, occupancy


def _manifest(world, sessions: list, occupancy: list, cars: list, seed: int, epoch: float = EPOCH) -> dict:
    """The manifest of simulated sessions (keys in the module docstring)."""
    from dyngrid import __version__

    park = world.parking
    n_spots = 0 if park is None else len(park["spots"])
    laser = world.laser
    manifest = {
        "simulator": "dyngrid.sim", "simulator_version": SIM_VERSION, "dyngrid_version": __version__,
        "world": world.name, "seed": int(seed), "epoch": epoch,
        "bounds": list(world.bounds), "resolution": world.resolution,
        "static_map": "static.yaml",
        "laser": asdict(laser), "odometry": asdict(world.odometry),
        "robot": {"speed": world.robot.speed, "turn_rate": world.robot.turn_rate},
        "beam_label_codes": {"0": "no_return", "1": "static", "2": "semi_static", "3": "dynamic",
                             "4": "dropout", "5": "spurious"},
        "sessions": sessions,
        "static_objects": [{"name": o.name, "kind": o.kind,
                            "polygons": [_r(p) for p in o.shape.polygons],
                            "segments": _r(o.shape.segments), "circles": _r(o.shape.circles)}
                           for o in world.static],
    }
    if park is not None:
        occm = np.array(occupancy, dtype=bool).reshape(len(sessions), n_spots)
        spots = park["spots"]
        lanes = []
        for ln in park["lanes"]:
            y = float(ln[0, 1])
            below = spots[:, 3][spots[:, 3] <= y + 1e-9]
            above = spots[:, 1][spots[:, 1] >= y - 1e-9]
            lo = below.max() if below.size else world.bounds[1]
            hi = above.min() if above.size else world.bounds[3]
            lanes.append(_r(_rect_poly([float(ln[0, 0]), lo + LANE_MARGIN, float(ln[1, 0]),
                                        hi - LANE_MARGIN])))
        cxv = float(park["connector"][0, 0])
        half = float(spots[:, 0].min() - cxv) - LANE_MARGIN
        conn = _rect_poly([cxv - half, float(park["connector"][:, 1].min()) - 1.5, cxv + half,
                           float(park["connector"][:, 1].max()) + 1.5])
        manifest["spots"] = {
            "names": park["spot_names"],
            "polygons": [_r(_rect_poly(r)) for r in spots],
            "occupancy": [[int(v) for v in row] for row in occm],
            "occupied_fraction": _r(occm.mean(axis=0) if len(sessions) else np.zeros(n_spots)),
        }
        manifest["entrance"] = _r(park["entrance"])
        manifest["lanes"] = lanes
        manifest["connector"] = _r(conn)
        manifest["cars"] = [{"name": c["name"], "spot": c["spot"], "spot_name": park["spot_names"][c["spot"]],
                             "t0": round(c["t0"], 3), "t1": round(c["t1"], 3), "center": _r(c["center"]),
                             "yaw": round(c["yaw"], 6), "size": _r(c["size"]),
                             **({"day": c["day"]} if "day" in c else {})} for c in cars]
    return manifest


def parking_world(sessions: int = 12, start_hour: float = 7.0, duration: float = 180.0,
                  max_range: float = 30.0, every: float = 1.0):
    """The built-in parking-lot :class:`~dyngrid.sim.world.World` (see :mod:`dyngrid.sim.parking`)."""
    from dyngrid.sim.parking import parking_lot_dict
    from dyngrid.sim.world import world_from_dict

    return world_from_dict(parking_lot_dict(sessions, start_hour, duration, max_range, every=every), None)

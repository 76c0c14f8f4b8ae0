"""Preparation of a day: the maps and dynamic grids every experiment needs, built once and cached.

A *day* is a directory with a ``manifest.json`` in the layout of the simulator (:mod:`dyngrid.sim.day`)::

    {"resolution": 0.1, "static_map": "static.yaml",
     "sessions": [{"name": "s01_0700", "log": "s01_0700.log", "map": "s01_0700.yaml"}, ...]}

Only ``sessions[*].name`` and ``sessions[*].log`` are required (logs need TRUEPOS lines or corrected poses);
``map`` (a session's ground-truth map) and ``static_map`` (the empty place) are optional — without a
session map MCL-GT's map is mapped from that session's TRUEPOS, without ``static_map`` the static baselines
cannot run.  Real sessions in this layout work the same.

Built under ``RESULTS/cache/`` (Tipaldi et al. 2013, Sec. 6.2):

``all_sessions.log``, ``mcl_s.yaml``
    MCL-S: every session concatenated into one run (:func:`dyngrid.sim.concat.concat_logs`) and mapped with
    known poses (log-odds, *Probabilistic Robotics* Table 9.1) on the static map's grid; also the prior m0
    of RBPF-HMM.
``gt/<session>.yaml``
    MCL-GT maps mapped from TRUEPOS, only for sessions whose manifest entry has no ``map``.
``mapped/<session>.yaml``
    Every session's own log mapped from its TRUEPOS (log-odds, like MCL-S): the stored maps of the experience
    maps (Sec. 6.4) — what a robot that drove that session knows of it, unlike the simulator's exact map.
``dynamic/<session>.npz``
    The dynamic grid learned leave-one-out on the *other* sessions (Baum–Welch EM by default).

``cache/prepare.json`` records each finished artifact with the SHA-256 of the manifest it was built from;
an artifact counts as present only when recorded (a killed preparation leaves no half-written map behind),
and a cache built from another day is refused rather than silently reused.
"""

from __future__ import annotations

import hashlib
import json
import math
import os
from dataclasses import dataclass
from pathlib import Path

from dyngrid.errors import InputError, OptionError

CACHE_FORMAT = 1


@dataclass(frozen=True)
class DaySession:
    """One session of a day: its name, log, ground-truth map (if any) and start [s since midnight or 0]."""

    name: str
    log: str
    gt_map: str | None
    start_s: float = 0.0
    day: int = 1  # the manifest's day (1-based) on several days


@dataclass(frozen=True)
class PreparedDay:
    """Paths of everything the runs of a day read (plain strings: it travels to workers by pickle)."""

    data_dir: str
    manifest_sha256: str
    sessions: tuple
    static_map: str | None
    mcl_s_map: str | None
    gt_maps: tuple  # ((session, yaml), ...)
    dynamic: tuple  # ((session, npz), ...)
    resolution: float
    mapped_maps: tuple = ()  # ((session, yaml), ...): each session mapped from its own log
    smoothed: tuple = ()  # ((session, npz), ...): the dynamic grid's smoothed belief at the session's start
    earlier_maps: tuple = ()  # ((session, yaml), ...): the sessions before it joined and mapped (--history earlier)
    earlier_dynamic: tuple = ()  # ((session, npz), ...): the dynamic grid learned on the sessions before it
    earlier_periodic: tuple = ()  # ((session, npz), ...): the same with the time-aware model


    def session(self, name: str) -> DaySession:
        for s in self.sessions:
            if s.name == name:
                return s
        raise OptionError(f"no session {name!r} in {self.data_dir}; sessions: "
                          f"{', '.join(s.name for s in self.sessions)}")

    @property
    def session_names(self) -> tuple:
        return tuple(s.name for s in self.sessions)

    @staticmethod
    def _lookup(pairs, name: str, missing: str) -> str:
        for k, v in pairs:
            if k == name:
                return v
        raise OptionError(missing)

    def gt_map(self, name: str) -> str:
        return self._lookup(self.gt_maps, name, f"no ground-truth map of session {name!r} was prepared")

    def mapped_map(self, name: str) -> str:
        return self._lookup(self.mapped_maps, name, f"no map of session {name!r} mapped from its log was "
                            "prepared (prepare with need={'mapped'})")

    def dynamic_grid(self, name: str) -> str:
        return self._lookup(self.dynamic, name, f"no leave-one-out dynamic grid of session {name!r} was prepared "
                            "(prepare with need={'dynamic'})")

    def smoothed_belief(self, name: str) -> str:
        return self._lookup(self.smoothed, name, f"no smoothed belief of session {name!r} was prepared (prepare "
                            "with need={'smoothed'})")

    def earlier_sessions(self, name: str) -> tuple:
        """The sessions listed before ``name`` in the manifest (the day's order: the earlier ones)."""
        names = self.session_names
        self.session(name)
        return names[:names.index(name)]

    def earlier_map(self, name: str) -> str:
        return self._lookup(self.earlier_maps, name, f"no map of the sessions before {name!r} was prepared "
                            "(--history earlier: the day's opening session has no sessions before it)")

    def earlier_grid(self, name: str) -> str:
        return self._lookup(self.earlier_dynamic, name, f"no dynamic grid of the sessions before {name!r} was "
                            "prepared (--history earlier: the day's opening session has no sessions before it)")

    def earlier_periodic_grid(self, name: str) -> str:
        return self._lookup(self.earlier_periodic, name, f"no time-aware grid of the sessions before {name!r} "
                            "was prepared (--history earlier: the day's opening session has no sessions before it)")

    def to_dict(self) -> dict:
        return {"data_dir": self.data_dir, "manifest_sha256": self.manifest_sha256,
                "sessions": [vars(s) for s in self.sessions], "static_map": self.static_map,
                "mcl_s_map": self.mcl_s_map, "gt_maps": dict(self.gt_maps), "dynamic": dict(self.dynamic),
                "resolution": self.resolution, "mapped_maps": dict(self.mapped_maps),
                **({"smoothed": dict(self.smoothed)} if self.smoothed else {}),
                **({"earlier_maps": dict(self.earlier_maps)} if self.earlier_maps else {}),
                **({"earlier_dynamic": dict(self.earlier_dynamic)} if self.earlier_dynamic else {}),
                **({"earlier_periodic": dict(self.earlier_periodic)} if self.earlier_periodic else {})}


def read_day(data_dir) -> tuple[dict, tuple, str]:
    """``(manifest, sessions, sha256)`` of a day directory; bad manifests raise :class:`InputError`."""
    d = Path(data_dir)
    man = d / "manifest.json"
    if not d.is_dir():
        raise InputError("the day directory does not exist", d)
    if not man.exists():
        raise InputError("no manifest.json here (a day directory needs one: see dyngrid simulate parking-lot)", d)
    raw = man.read_bytes()
    try:
        doc = json.loads(raw)
    except ValueError as err:
        raise InputError(f"not valid JSON: {err}", man) from None
    if not isinstance(doc, dict) or not isinstance(doc.get("sessions"), list) or not doc["sessions"]:
        raise InputError("needs a non-empty list 'sessions'", man, field="sessions")
    sessions, seen = [], set()
    for i, s in enumerate(doc["sessions"]):
        if not isinstance(s, dict) or "name" not in s or "log" not in s:
            raise InputError("each session needs 'name' and 'log'", man, field=f"sessions[{i}]")
        name = str(s["name"])
        if name in seen or "/" in name or not name:
            raise InputError(f"session name {name!r} is empty, repeated or contains '/'", man,
                             field=f"sessions[{i}].name")
        seen.add(name)
        if not isinstance(s["log"], str) or not isinstance(s.get("map", ""), (str, type(None))):
            raise InputError("log and map are file names", man, field=f"sessions[{i}]")
        log = d / s["log"]
        if not log.exists():
            raise InputError(f"the log {log} of session {name} does not exist", man, field=f"sessions[{i}].log")
        gt = s.get("map")
        if gt is not None:
            gt = d / gt
            if not gt.exists():
                raise InputError(f"the map {gt} of session {name} does not exist", man,
                                 field=f"sessions[{i}].map")
            gt = str(gt)
        start_s = s.get("start_s", 0.0)
        if isinstance(start_s, bool) or not isinstance(start_s, (int, float)) or not math.isfinite(start_s):
            raise InputError(f"expected a finite number of seconds, got {start_s!r}", man,
                             field=f"sessions[{i}].start_s")
        dnum = s.get("day", 1)
        if isinstance(dnum, bool) or not isinstance(dnum, int) or dnum < 1:
            raise InputError(f"expected a day number >= 1, got {dnum!r}", man, field=f"sessions[{i}].day")
        sessions.append(DaySession(name, str(log), gt, float(start_s), dnum))
    if "static_map" in doc and doc["static_map"] is not None and not (d / doc["static_map"]).exists():
        raise InputError(f"the static map {d / doc['static_map']} does not exist", man, field="static_map")
    return doc, tuple(sessions), hashlib.sha256(raw).hexdigest()


class _Record:
    """``cache/prepare.json``: finished artifacts, written atomically after each one."""

    def __init__(self, cache: Path, sha: str, data_dir: str, miss_range: float = 0.0):
        self.path = cache / "prepare.json"
        self.sha = sha
        if self.path.exists():
            try:
                doc = json.loads(self.path.read_text())
            except ValueError:
                raise InputError("the cache record is corrupt; delete the cache directory", self.path) from None
            if doc.get("manifest_sha256") != sha:
                raise OptionError(f"{cache} was prepared from another day ({doc.get('data_dir')}); use another "
                                  "--out or delete that cache directory")
            made = doc.get("miss_range", 0.0)  # caches written before the option: no misses
            if made != miss_range:
                raise OptionError(f"{cache} was prepared with no-return beams giving {made:g} m of misses, not "
                                  f"{miss_range:g} m; use another --out (or --miss-range {made:g})")
            self.doc = doc
        else:
            self.doc = {"format": CACHE_FORMAT, "manifest_sha256": sha, "data_dir": data_dir,
                        "miss_range": miss_range, "artifacts": {}}

    def has(self, key: str, path: Path) -> bool:
        return key in self.doc["artifacts"] and path.exists()

    def add(self, key: str, path: Path, **info) -> None:
        self.doc["artifacts"][key] = {"path": str(path), **info}
        tmp = self.path.with_suffix(".json.tmp")
        tmp.write_text(json.dumps(self.doc, indent=1) + "\n")
        os.replace(tmp, self.path)


def _mapping_options(resolution: float, max_range: float, miss_range: float = 0.0):
    from dyngrid.mapping.occupancy import MappingOptions

    return MappingOptions(resolution=resolution, max_range=max_range, miss_range=miss_range)


def _forward_maps(day, wanted, geom, resolution, miss_range: float = 0.0):
    """For each session of ``wanted`` (names of ``day``, in any order), ``(name, earlier names, scans, map)``:
    the sessions before it mapped as one run like MCL-S (log-odds from TRUEPOS, else the corrected poses, on
    ``geom``), from one pass over the sessions in order (the joined run's log-odds after the sessions before
    ``s`` are the state at the start of ``s``)."""
    import numpy as np

    from dyngrid.grid.gridmap import GridMap
    from dyngrid.io.carmen import read_scanlog
    from dyngrid.mapping.occupancy import integrate_scans, logodds_to_prob, select_poses

    names = [s.name for s in day]
    last = max(names.index(n) for n in wanted)
    logodds = seen = None
    scans = 0
    for i, s in enumerate(day[:last + 1]):
        if s.name in wanted and i > 0:
            prob = logodds_to_prob(logodds, seen).reshape(geom.height, geom.width)
            yield s.name, names[:i], scans, GridMap(prob, geom.resolution, (geom.origin_x, geom.origin_y, 0.0))
        if i == last:
            break
        log = read_scanlog(s.log)
        res = float(resolution if resolution is not None else geom.resolution)
        opt = _mapping_options(res, log.laser.max_range, miss_range)
        if logodds is None:
            logodds = np.full(geom.num_cells, opt.l_0, dtype=np.float64)
            seen = np.zeros(geom.num_cells, dtype=np.bool_)
        poses = select_poses(log, "true_pose" if log.true_pose is not None else "pose")
        ranges = np.asarray(log.ranges, dtype=np.float64)
        max_range = float(opt.max_range)
        integrate_scans(logodds, seen, poses, log.laser.angles, ranges, geom, opt, max_range,
                        min(float(opt.miss_range), max_range))
        scans += len(log)


def prepare_day(data_dir, results_dir, *, need=("mcl_s", "gt", "dynamic"), learn_method: str = "em",
                sessions=None, miss_range: float = 0.0, progress=None) -> PreparedDay:
    """Build (or find in the cache) what the experiments of a day need.

    Parameters
    ----------
    data_dir : str or Path
        Day directory with ``manifest.json``.
    results_dir : str or Path
        ``RESULTS``; the cache goes to ``RESULTS/cache``.
    need : iterable of {"mcl_s", "gt", "mapped", "dynamic", "smoothed", "mcl_s_earlier", "dynamic_earlier"}
        What to build: the MCL-S map, MCL-GT maps of sessions without one, every session mapped from its log
        (experience maps), leave-one-out dynamic grids, and (``"smoothed"``, implies ``"dynamic"``) each
        session's smoothed belief at its first scan: every cell's posterior under the session's leave-one-out
        grid given the other sessions' records before and after, from the stationary belief before a cell's
        first record (:func:`dyngrid.hmm.learn.smoothed_belief_at`, written as ``cache/dynamic/<session>.smoothed.npz``
        with ``belief`` (H, W) and ``time`` [s]); for the lifelong setting (``history="earlier"``), for each
        session after the first, the sessions before it joined and mapped like MCL-S (``"mcl_s_earlier"``,
        ``cache/earlier/<session>.yaml``) and the dynamic grid learned on them (``"dynamic_earlier"``,
        ``cache/earlier/<session>.npz``; ``"periodic_earlier"``: the same grid with the time-aware model,
        ``cache/earlier/<session>.periodic.npz``), the maps from one forward pass over the sessions and the
        grids from one ray tracing of them.
    learn_method : {"em", "count"}
        Estimator of the dynamic grids.
    sessions : iterable of str, optional
        Build per-session artifacts (GT maps, dynamic grids) only for these (the learning always uses all
        other sessions of the day; the experience maps are built for every session).
    miss_range : float
        Metres of misses a no-return reading gives in every map and every grid's records (default 0: none, as
        ``dyngrid map`` and ``dyngrid learn``; where no-return beams really cross open space, e.g. outdoors
        within the laser's range, the laser's maximum range).  Recorded in the cache, which refuses another
        value.
    progress : callable, optional
        Called with one line of text per artifact built.

    Returns
    -------
    PreparedDay
    """
    need = set(need)
    if "smoothed" in need:
        need.add("dynamic")
    bad = need - {"mcl_s", "gt", "mapped", "dynamic", "smoothed", "mcl_s_earlier", "dynamic_earlier",
                  "periodic_earlier"}
    if bad:
        raise OptionError(f"unknown artifacts {sorted(bad)}")
    if learn_method not in ("em", "count"):
        raise OptionError(f"learn_method must be em or count, got {learn_method!r}")
    miss_range = float(miss_range)
    if not (math.isfinite(miss_range) and miss_range >= 0.0):
        raise OptionError(f"miss_range must be a finite number >= 0, got {miss_range!r}")
    say = progress or (lambda _msg: None)
    doc, day, sha = read_day(data_dir)
    names = [s.name for s in day]
    wanted = names if sessions is None else list(sessions)
    for w in wanted:
        if w not in names:
            raise OptionError(f"no session {w!r} in {data_dir}; sessions: {', '.join(names)}")
    if "dynamic" in need and len(day) < 2:
        raise InputError("leave-one-out learning needs at least two sessions", Path(data_dir) / "manifest.json")
    cache = Path(results_dir) / "cache"
    cache.mkdir(parents=True, exist_ok=True)
    rec = _Record(cache, sha, str(Path(data_dir).resolve()), miss_range)
    data = Path(data_dir)
    static_map = str(data / doc["static_map"]) if doc.get("static_map") else None

    logs: dict = {}

    def log_of(s: DaySession):
        from dyngrid.io.carmen import read_scanlog

        if s.name not in logs:
            logs[s.name] = read_scanlog(s.log)
        return logs[s.name]

    def geometry():
        from dyngrid.grid.traversal import GridGeometry
        from dyngrid.io.mapserver import load_map

        if static_map is not None:
            return GridGeometry.of(load_map(static_map)), load_map(static_map)
        if mcl_s is not None:
            return GridGeometry.of(load_map(mcl_s)), None
        return None, None

    def map_of(log):
        """Log-odds map of ``log`` from its TRUEPOS (else its corrected poses) on the day's grid."""
        from dyngrid.mapping.occupancy import build_occupancy_map

        geom, _ = geometry()
        res = float(doc.get("resolution", geom.resolution if geom is not None else 0.1))
        return build_occupancy_map(log, poses="true_pose" if log.true_pose is not None else "pose",
                                   options=_mapping_options(res, log.laser.max_range, miss_range), geometry=geom)

    def joined_map(sessions, joined: Path, path: Path) -> int:
        """``sessions`` joined into one run (the log ``joined``) and mapped like MCL-S to ``path``; the scans."""
        from dyngrid.io.carmen import read_scanlog
        from dyngrid.io.mapserver import save_map
        from dyngrid.sim.concat import concat_logs

        concat_logs([o.log for o in sessions], joined)
        log = read_scanlog(joined)
        save_map(map_of(log), path, mode="scale")
        return len(log)

    def learned_with(key: str, p: Path, wanted_here: bool) -> None:
        """Refuse a cached grid learned with another estimator than the one asked for."""
        from dyngrid.io.npz import npz_headers

        made = rec.doc["artifacts"][key].get("method")
        if wanted_here and made is not None and made != learn_method:
            raise OptionError(f"the cached dynamic grid {p} was learned with {made}, not {learn_method}; "
                              "use another --out (or --learn " + made + ")")
        if wanted_here and "transitions" not in npz_headers(str(p)):
            raise OptionError(f"the cached dynamic grid {p} holds no transition counts (an older dyngrid learned "
                              "it; the \"changed\" rule needs them): use another --out, or delete the cache")

    # ---------------------------------------------------------------- MCL-S: all sessions as one run
    mcl_s = None
    mcl_s_path = cache / "mcl_s.yaml"
    if need & {"mcl_s", "dynamic", "mcl_s_earlier", "dynamic_earlier", "periodic_earlier"}:
        if not rec.has("mcl_s", mcl_s_path):
            n = joined_map(day, cache / "all_sessions.log", mcl_s_path)
            rec.add("mcl_s", mcl_s_path, sessions=names, scans=n)
            say(f"MCL-S map: {len(day)} sessions as one run ({n} scans) -> {mcl_s_path}")
        mcl_s = str(mcl_s_path)

    def mapped_from_log(kind: str, s: DaySession, what: str) -> str | None:
        """``cache/<kind>/<session>.yaml``: the session's log mapped from its poses (built once when ``kind``
        is needed for a wanted session); its path when it exists."""
        p = cache / kind / f"{s.name}.yaml"
        # every session's own map is an experience of the others: built for all of them
        if kind in need and (s.name in wanted or kind == "mapped") and not rec.has(f"{kind}/{s.name}", p):
            from dyngrid.io.mapserver import save_map

            p.parent.mkdir(exist_ok=True)
            save_map(map_of(log_of(s)), p, mode="scale")
            rec.add(f"{kind}/{s.name}", p)
            say(f"{what} of {s.name} mapped from its poses -> {p}")
        return str(p) if rec.has(f"{kind}/{s.name}", p) else None

    # ---------------------------------------------------------------- MCL-GT maps
    gt_maps = []
    for s in day:
        p = s.gt_map if s.gt_map is not None else mapped_from_log("gt", s, "MCL-GT map")
        if p is not None:
            gt_maps.append((s.name, p))

    # ---------------------------------------------------------------- every session mapped from its log
    mapped = []
    for s in day:
        p = mapped_from_log("mapped", s, "experience map")
        if p is not None:
            mapped.append((s.name, p))

    def learn_to(sessions, p: Path | None, obs=None, periodic: bool = False):
        """The dynamic grid learned (``learn_method``) on ``sessions`` (or on the records ``obs`` of them),
        written to ``p``: on the day's grid, the prior for unobserved cells from the empty-place map (else the
        MCL-S map).  ``p`` None: return ``(grid, grid with the time-aware model)`` instead (the second None
        unless ``periodic``: :func:`dyngrid.hmm.periodic.learn_periodic` with its default options on the same
        records, the rates the same)."""
        import dataclasses

        import numpy as np

        from dyngrid.grid.traversal import GridGeometry
        from dyngrid.hmm.dynamic_grid import from_learn_result
        from dyngrid.hmm.learn import LearnOptions, learn_rates
        from dyngrid.hmm.observations import collect_observations
        from dyngrid.io.mapserver import load_map

        base = load_map(static_map) if static_map is not None else load_map(mcl_s)
        geom = GridGeometry.of(load_map(mcl_s))
        if GridGeometry.of(base) != geom:  # the prior must lie on the learning grid
            base = load_map(mcl_s)
        opt = LearnOptions(method=learn_method)
        if obs is None:
            obs = collect_observations([log_of(o) for o in sessions], geom, poses="auto", miss_range=miss_range)
        result = learn_rates(obs, opt, prior_occupancy=base.prob)
        dg = from_learn_result(result, geom, opt, origin=base.origin)
        if p is None:
            timed = None
            if periodic:
                from dyngrid.hmm.periodic import learn_periodic

                unseen = opt.unobserved_occupancy  # as 'dyngrid learn --model periodic'
                prior = base.prob if unseen is None else np.full(base.shape, float(unseen))
                timed = dataclasses.replace(dg, periodic=learn_periodic(obs, prior_occupancy=prior))
            return dg, timed
        dg.save(p)  # atomic

    # ---------------------------------------------------------------- leave-one-out dynamic grids
    dynamic = []
    if "dynamic" in need:
        (cache / "dynamic").mkdir(exist_ok=True)
    for s in day:
        p = cache / "dynamic" / f"{s.name}.npz"
        if "dynamic" in need and s.name in wanted and not rec.has(f"dynamic/{s.name}", p):
            import time

            tic = time.perf_counter()
            others = [o for o in day if o.name != s.name]
            learn_to(others, p)
            rec.add(f"dynamic/{s.name}", p, learned_on=[o.name for o in others], method=learn_method)
            say(f"dynamic grid without {s.name}: learned ({learn_method}) on {len(others)} sessions in "
                f"{time.perf_counter() - tic:.1f} s -> {p}")
        if rec.has(f"dynamic/{s.name}", p):
            learned_with(f"dynamic/{s.name}", p, "dynamic" in need)
            dynamic.append((s.name, str(p)))

    # ---------------------------------------------------------------- smoothed beliefs at session starts
    smoothed = []
    all_obs = None
    grids = dict(dynamic)
    for s in day:
        p = cache / "dynamic" / f"{s.name}.smoothed.npz"
        if "smoothed" in need and s.name in wanted and s.name in grids and not rec.has(f"smoothed/{s.name}", p):
            import time

            import numpy as np

            from dyngrid.grid.traversal import GridGeometry
            from dyngrid.hmm.dynamic_grid import load_dynamic
            from dyngrid.hmm.learn import smoothed_belief_at
            from dyngrid.hmm.observations import collect_observations
            from dyngrid.io.mapserver import load_map

            tic = time.perf_counter()
            if all_obs is None:  # every session's records once; each session drops its own
                all_obs = collect_observations([log_of(o) for o in day], GridGeometry.of(load_map(mcl_s)),
                                               poses="auto", miss_range=miss_range)
            dg = load_dynamic(grids[s.name])
            t0 = float(log_of(s).timestamps[0])
            belief = smoothed_belief_at(all_obs.without([names.index(s.name)]), dg, t0).reshape(dg.shape)
            tmp = p.with_name(p.stem + ".tmp.npz")
            np.savez_compressed(tmp, belief=belief, time=np.float64(t0))
            os.replace(tmp, p)
            rec.add(f"smoothed/{s.name}", p, grid=grids[s.name], time=t0)
            say(f"smoothed belief of {s.name} at its start from the other sessions in "
                f"{time.perf_counter() - tic:.1f} s -> {p}")
        if rec.has(f"smoothed/{s.name}", p):
            smoothed.append((s.name, str(p)))

    # ---------------------------------------------------------------- the lifelong setting: earlier sessions
    # One forward pass over the sessions in time order gives every map of "the sessions before": the log-odds
    # of the joined run after the sessions before s are the state before s (the same updates in the same
    # order).  The grids come from one ray tracing of the sessions up to the last one wanted, each learned on
    # the records of the sessions before it (CellObservations.without: equal to tracing them afresh).
    earlier_maps, earlier_dynamic, earlier_periodic = [], [], []
    paths = {s.name: (cache / "earlier" / f"{s.name}.yaml", cache / "earlier" / f"{s.name}.npz",
                      cache / "earlier" / f"{s.name}.periodic.npz") for s in day}
    evaluable = [s for i, s in enumerate(day) if i > 0 and s.name in wanted]
    map_todo = [s.name for s in evaluable if "mcl_s_earlier" in need
                and not rec.has(f"earlier_map/{s.name}", paths[s.name][0])]
    if map_todo:
        import time

        from dyngrid.io.mapserver import save_map

        (cache / "earlier").mkdir(exist_ok=True)
        tic = time.perf_counter()
        for name, before, scans, prob_map in _forward_maps(day, map_todo, geometry()[0], doc.get("resolution"),
                                                                 miss_range):
            pm = paths[name][0]
            save_map(prob_map, pm, mode="scale")
            rec.add(f"earlier_map/{name}", pm, sessions=before, scans=scans)
            say(f"map of the {len(before)} sessions before {name} ({scans} scans, forward pass "
                f"{time.perf_counter() - tic:.1f} s so far) -> {pm}")
    grid_todo = [s.name for s in evaluable
                 if ("dynamic_earlier" in need and not rec.has(f"earlier_dynamic/{s.name}", paths[s.name][1]))
                 or ("periodic_earlier" in need and not rec.has(f"earlier_periodic/{s.name}", paths[s.name][2]))]
    if grid_todo:
        import time

        from dyngrid.grid.traversal import GridGeometry
        from dyngrid.hmm.observations import collect_observations
        from dyngrid.io.mapserver import load_map

        (cache / "earlier").mkdir(exist_ok=True)
        tic = time.perf_counter()
        last = max(names.index(n) for n in grid_todo)
        upto = day[:last]  # the records of the sessions before the last one wanted
        starts = [float(log_of(o).timestamps[0]) for o in upto]
        if any(b < a for a, b in zip(starts, starts[1:])):
            raise InputError("--history earlier needs the sessions of the manifest in time order",
                             Path(data_dir) / "manifest.json", field="sessions")
        obs = collect_observations([log_of(o) for o in upto], GridGeometry.of(load_map(mcl_s)), poses="auto",
                                   miss_range=miss_range)
        logs.clear()
        say(f"records of the {len(upto)} sessions before {day[last].name} traced in "
            f"{time.perf_counter() - tic:.1f} s")
        for name in grid_todo:
            i = names.index(name)
            sub = obs.without(list(range(i, len(upto))))
            before = names[:i]
            todo = [(key, kind, pth) for key, kind, pth in
                    (("dynamic_earlier", "earlier_dynamic", paths[name][1]),
                     ("periodic_earlier", "earlier_periodic", paths[name][2]))
                    if key in need and not rec.has(f"{kind}/{name}", pth)]
            tic = time.perf_counter()
            timed = any(k == "periodic_earlier" for k, _, _ in todo)
            grids = learn_to(None, None, obs=sub, periodic=timed)
            learn_s = round(time.perf_counter() - tic, 2)  # the rates and (timed) the time-aware model
            for key, kind, pth in todo:  # the homogeneous grid and the same rates with the time-aware model
                dg = grids[key == "periodic_earlier"]
                dg.save(pth)  # atomic
                rec.add(f"{kind}/{name}", pth, learned_on=before, method=learn_method, model=dg.model,
                        learn_s=learn_s)
            say(f"grids of the {len(before)} sessions before {name}: rates ({learn_method})"
                f"{' and the time-aware model' if timed else ''} learned in {learn_s:.1f} s -> "
                f"{', '.join(str(p) for _, _, p in todo)}")
            del sub
        del obs
    for s in evaluable:
        pm, pd, pp = paths[s.name]
        if rec.has(f"earlier_map/{s.name}", pm):
            earlier_maps.append((s.name, str(pm)))
        if rec.has(f"earlier_dynamic/{s.name}", pd):
            learned_with(f"earlier_dynamic/{s.name}", pd, "dynamic_earlier" in need)
            earlier_dynamic.append((s.name, str(pd)))
        if rec.has(f"earlier_periodic/{s.name}", pp):
            learned_with(f"earlier_periodic/{s.name}", pp, "periodic_earlier" in need)
            earlier_periodic.append((s.name, str(pp)))

    return PreparedDay(str(Path(data_dir)), sha, day, static_map, mcl_s, tuple(gt_maps), tuple(dynamic),
                       float(doc.get("resolution", 0.1)), tuple(mapped), tuple(smoothed), tuple(earlier_maps),
                       tuple(earlier_dynamic), tuple(earlier_periodic))

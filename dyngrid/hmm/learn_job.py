"""Learn a dynamic occupancy grid from sessions of one place and write what ``dyngrid learn`` writes: :func:`learn_logs`.

A :class:`LearnJob` names the session logs, the static map and the outputs and carries the typed options
(:class:`dyngrid.hmm.learn.LearnOptions`, and for the periodic model :class:`dyngrid.hmm.periodic.PeriodicOptions`).
:func:`learn_logs` leaves out the excluded sessions, checks the map against the sessions (the resolution a
simulated day's manifest asks for; every pose on the map), reads the logs (:mod:`dyngrid.io.logs`), ray traces
every scan from its corrected pose (:func:`dyngrid.hmm.observations.collect_observations`), learns each cell's
rates (:func:`dyngrid.hmm.learn.learn_rates`) and on request the periodic model
(:func:`dyngrid.hmm.periodic.learn_periodic`), writes the grid (.npz, :mod:`dyngrid.hmm.dynamic_grid`) and on
request its picture, and returns the counts and timings of the run.
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable


@dataclass(frozen=True, eq=False)
class LearnJob:
    """One ``dyngrid learn`` run.

    ``logs``: CARMEN logs or ROS bags of the sessions, or directories with a manifest.json
    (:func:`expand_logs`); ``map``: the static map YAML (the grid, and the prior of unseen cells); ``out``: the
    .npz; ``png``: also draw the result there (None: no picture).  ``options``: the rate learner's;
    ``periodic``: the periodic model's (None: the HMM only).  ``exclude``: sessions left out, each a path, file
    name or session name that must match one of the logs.  ``poses``: ``auto``, ``true`` or ``pose``
    (:func:`dyngrid.hmm.observations.corrected_poses`); ``max_range``, ``miss_range``: as
    :func:`dyngrid.hmm.observations.collect_observations`; ``topics``: the ROS bag topics
    (:class:`dyngrid.io.rosbag.BagTopics`; None: the defaults).
    """

    logs: tuple
    map: str
    out: str
    options: Any
    periodic: Any = None
    png: str | None = None
    exclude: tuple = field(default_factory=tuple)
    poses: str = "auto"
    max_range: float | None = None
    miss_range: float = 0.0
    topics: Any = None


def expand_logs(items) -> list[Path]:
    """Paths of the session logs; a directory with manifest.json stands for its sessions."""
    from dyngrid.errors import InputError
    from dyngrid.io.rosbag import is_rosbag

    out = []
    for it in items:
        p = Path(it)
        if p.is_dir() and not is_rosbag(p):
            man = p / "manifest.json"
            if not man.exists():
                raise InputError("a directory argument needs a manifest.json (or list the logs)", p)
            try:
                sessions = json.loads(man.read_text())["sessions"]
                out.extend(p / s["log"] for s in sessions)
            except (ValueError, KeyError, TypeError) as err:
                raise InputError(f"cannot read the session list: {err}", man, field="sessions") from None
        else:
            out.append(p)
    return out


def manifest_resolution(path):
    """The grid resolution a simulated session's manifest.json (next to the log) asks for and that file, or
    ``(None, None)``."""
    man = path.parent / "manifest.json"
    if not man.exists():
        return None, None
    try:
        data = json.loads(man.read_text())
        names = {s.get("log") for s in data.get("sessions", [])}
        if path.name not in names:
            return None, None
        return float(data["resolution"]), man
    except (ValueError, KeyError, TypeError):
        return None, None


def _kept(paths, exclude):
    """The paths no entry of ``exclude`` matches; an entry that matches none is an OptionError."""
    from dyngrid.errors import OptionError

    keep, used_excl = [], set()
    for p in paths:
        hit = [e for e in exclude
               if Path(e).resolve() == p.resolve() or e in (p.name, p.stem, p.stem.split(".")[0])]
        if hit:
            used_excl.update(hit)
        else:
            keep.append(p)
    unused = [e for e in exclude if e not in used_excl]
    if unused:
        raise OptionError(f"--exclude {unused[0]} matches none of the logs")
    if not keep:
        raise OptionError("every log was excluded; nothing to learn from")
    return keep


def learn_logs(job: LearnJob, *, topics_for: Callable | None = None) -> dict:
    """Run ``job`` (module docstring) and return its summary.

    ``topics_for``: called with the paths of the sessions kept, returns their bag topics (and may reject
    them); given, it stands for ``job.topics``.

    The summary: ``out``; ``sessions``, ``scans``, ``records`` (cell observations), ``cells``, ``observed``
    (cells with observations), ``dynamic`` (cells of the grid's dynamic mask); ``method``; with EM
    ``iterations_median``, ``iterations_max`` over the observed cells; ``read_s``, ``trace_s``, ``learn_s``,
    ``fit_s`` (the periodic model; 0 without it) [s]; ``model``; ``bytes_per_cell``
    (:meth:`dyngrid.hmm.dynamic_grid.DynamicGrid.bytes_per_cell`); periodic: ``components`` and
    ``components_used``, the number of observed cells using 0, 1, ... ``components`` components.
    """
    import time

    import numpy as np

    from dyngrid.errors import InputError, OptionError
    from dyngrid.grid.traversal import GridGeometry
    from dyngrid.hmm.dynamic_grid import from_learn_result
    from dyngrid.hmm.learn import learn_rates
    from dyngrid.hmm.observations import collect_observations, corrected_poses
    from dyngrid.io.logs import read_log
    from dyngrid.io.mapserver import load_map

    opt, popt = job.options, job.periodic
    paths = expand_logs(job.logs)
    static = load_map(job.map)
    geom = GridGeometry.of(static)
    if popt is not None:
        from dyngrid.limits import MAX_ARRAY_BYTES

        if geom.num_cells * popt.components * 4 > MAX_ARRAY_BYTES:
            raise OptionError(f"--components {popt.components} on {geom.num_cells:,} cells makes arrays of "
                              f"{geom.num_cells * popt.components * 4:,} bytes, more than dyngrid reads back "
                              f"({MAX_ARRAY_BYTES:,}, dyngrid.limits.MAX_ARRAY_BYTES); use fewer components")
    keep = _kept(paths, job.exclude)
    for p in keep:
        res, man = manifest_resolution(p)
        if res is not None and abs(res - static.resolution) > 1e-9:
            raise InputError(f"the map's resolution is {static.resolution:g} m but the sessions' grid ({man}) "
                             f"is {res:g} m; learn on a map of that resolution", job.map, field="resolution")
    t0 = time.perf_counter()
    topics = job.topics if topics_for is None else topics_for(keep)
    logs = [read_log(p, topics=topics) for p in keep]
    t1 = time.perf_counter()
    # every pose must lie on the map: a map of another place or frame would learn garbage
    for log in logs:
        lp, _ = corrected_poses(log, job.poses)
        ok = np.isfinite(lp).all(axis=1)
        ix, iy = static.world_to_cell(lp[ok, :2])
        inside = static.in_bounds(ix, iy)
        if ok.any() and inside.mean() < 0.99:
            raise InputError(f"{100 * (1 - inside.mean()):.0f} % of the poses lie outside the map "
                             f"{job.map} (another place, or another frame?)", log.source, field="pose")
    obs = collect_observations(logs, geom, poses=job.poses, max_range=job.max_range, miss_range=job.miss_range)
    t2 = time.perf_counter()
    result = learn_rates(obs, opt, prior_occupancy=static.prob)
    t3 = time.perf_counter()
    periodic = None
    if popt is not None:
        from dyngrid.hmm.periodic import learn_periodic

        unobserved = opt.unobserved_occupancy
        prior = static.prob if unobserved is None else np.full(static.shape, float(unobserved))
        periodic = learn_periodic(obs, popt, prior_occupancy=prior)
    t4 = time.perf_counter()
    dg = from_learn_result(result, geom, opt, origin=static.origin, periodic=periodic)
    dg.save(job.out)
    if job.png:
        from dyngrid.hmm.plot import show_dynamic

        show_dynamic(job.out, job.png)
    seen = result.observed > 0
    summary = {"out": job.out, "sessions": len(logs), "scans": sum(len(g) for g in logs),
               "records": obs.num_records, "cells": geom.num_cells, "observed": int(seen.sum()),
               "dynamic": int(dg.dynamic_mask().sum()), "method": opt.method,
               "read_s": t1 - t0, "trace_s": t2 - t1, "learn_s": t3 - t2, "fit_s": 0.0 if periodic is None else t4 - t3,
               "model": "hmm" if periodic is None else "periodic", "bytes_per_cell": dg.bytes_per_cell()}
    if opt.method == "em":
        iters = result.iterations[seen]
        summary.update(iterations_median=int(np.median(iters)), iterations_max=int(iters.max()))
    if periodic is not None:
        used = periodic.used_components()[seen.reshape(periodic.shape)]
        summary.update(components=periodic.components,
                       components_used=[int((used == k).sum()) for k in range(periodic.components + 1)])
    return summary

"""SLAM over one log and write what ``dyngrid slam`` writes: :func:`run_slam`.

A :class:`SlamJob` names the log, the method (``graph``: :func:`dyngrid.slam.graph.graph_slam`; ``rbpf``:
:func:`dyngrid.slam.rbpf.rbpf_slam`) and the outputs.  :func:`run_slam` reads the log (:mod:`dyngrid.io.logs`),
settles the laser's fan of beams (:func:`dyngrid.slam.fan.resolve_fan`), runs the method, and writes the
trajectory (TUM), and on request the corrected log (CARMEN), an occupancy map of the corrected log
(map_server YAML + PGM), a picture of map and trajectory, the graph's consistency report and the statistics
(JSON).
"""

from __future__ import annotations

import sys
from dataclasses import dataclass
from typing import Any, Callable

METHODS = ("graph", "rbpf")


@dataclass(frozen=True, eq=False)
class SlamJob:
    """One ``dyngrid slam`` run.

    ``log``: CARMEN log or ROS bag with raw odometry; ``method``: ``graph`` or ``rbpf``; ``out``: the TUM
    trajectory, one pose per scan.  ``corrected_log``, ``map_out``, ``png``, ``stats``, ``report`` (graph
    only): further outputs (None: not written); ``map_resolution``: cell size of the map [m].  ``max_scans``:
    use only the first N scans (None: all); ``particles``, ``seed``: rbpf; ``refine``: graph, the final
    re-matching on the map; ``fov``: the laser's field of view [deg] (None: from the log); ``lenient``: skip
    (and count) malformed log lines; ``topics``: the ROS bag topics (:class:`dyngrid.io.rosbag.BagTopics`;
    None: the defaults).
    """

    log: str
    out: str
    method: str = "graph"
    corrected_log: str | None = None
    map_out: str | None = None
    map_resolution: float = 0.05
    png: str | None = None
    stats: str | None = None
    report: str | None = None
    max_scans: int | None = None
    particles: int = 30
    seed: int = 0
    refine: bool = True
    fov: float | None = None
    lenient: bool = False
    topics: Any = None


def _stderr(msg: str) -> None:
    print(f"dyngrid slam: {msg}", file=sys.stderr)


def run_slam(job: SlamJob, *, note: Callable[[str], None] | None = None) -> dict:
    """Run ``job`` (module docstring) and return what the statistics JSON holds: ``method``, ``log``,
    ``scans``, ``stats`` (the method's counts and ``t_wall`` [s]), ``options`` (the method's) and ``fan``.

    ``note``: called with each progress line and warning (default: printed to stderr after ``dyngrid slam:``).
    """
    import time
    from dataclasses import replace

    import numpy as np

    from dyngrid.errors import OptionError
    from dyngrid.io.carmen import write_scanlog
    from dyngrid.io.logs import read_log
    from dyngrid.io.outputs import write_json
    from dyngrid.io.tum import write_tum

    note = _stderr if note is None else note
    if job.method not in METHODS:
        raise OptionError(f"unknown SLAM method {job.method!r}; use one of {', '.join(METHODS)}")
    if job.report and job.method != "graph":
        raise OptionError("--report is for --method graph")
    t0 = time.perf_counter()
    log = read_log(job.log, lenient=job.lenient, topics=job.topics)
    if job.max_scans is not None:
        log = log.subset(slice(0, job.max_scans))
    note(f"{len(log)} scans, method {job.method}")
    from dyngrid.slam.fan import resolve_fan, states_angles

    log, fan = resolve_fan(log, job.fov, stated=job.fov is None and states_angles(job.log, job.lenient))
    if fan.get("note"):
        note(fan["note"])
    if job.method == "graph":
        from dyngrid.slam.graph import GraphSlamOptions, consistency_report, graph_slam, odometry_warning

        opt = GraphSlamOptions(final_refine=job.refine)
        res = graph_slam(log, opt)
        poses, stats, options = res.poses, res.stats, opt.as_dict()
        warn = odometry_warning(res)
        if warn:
            note(warn)
        if job.report:
            write_json(job.report, dict(consistency_report(res, log, opt), log=job.log, fan=fan), indent=1)
    else:
        from dyngrid.slam.rbpf import RBPFOptions, rbpf_slam

        opt = RBPFOptions(particles=job.particles)
        res = rbpf_slam(log, opt, seed=job.seed)
        poses, stats, options = res.poses, res.stats, opt.as_dict()
    write_tum(job.out, log.timestamps, poses, header=f"dyngrid slam --method {job.method} {job.log}")
    corrected = replace(log, pose=np.asarray(poses, dtype=float))
    if job.corrected_log:
        write_scanlog(job.corrected_log, corrected)
    gm = None
    if job.map_out or job.png:
        from dyngrid.mapping.occupancy import MappingOptions, build_occupancy_map

        gm = build_occupancy_map(corrected, "pose", MappingOptions(resolution=job.map_resolution))
        if job.map_out:
            from dyngrid.io.mapserver import save_map

            save_map(gm, job.map_out)
    if job.png:
        from dyngrid.slam.plot import plot_slam

        plot_slam(job.png, gm, poses, log.odom, title=f"{job.method} SLAM: {job.log}")
    stats = dict(stats, t_wall=time.perf_counter() - t0)
    record = {"method": job.method, "log": job.log, "scans": len(log), "stats": stats, "options": options,
              "fan": fan}
    if job.stats:
        write_json(job.stats, record, indent=2, default=float)
    return record

"""Sec. 6.1 of Tipaldi, Meyer-Delius & Burgard (IJRR 2013): SLAM over the whole changing day (Figs. 5–6).

The paper concatenates the 12 parking-lot sessions into one run ("the final and starting pose of the robot
were manually aligned to preserve continuity"), runs a graph SLAM (Olson's front end with SCGP) and an RBPF
SLAM (GMapping) on it, and then compares, on the estimated trajectory, the maps a *standard occupancy grid*
and the *dynamic occupancy grid* give at 9 am and at 6 pm with the true configuration of the lot (Fig. 6):
the standard grid keeps cars that left and misses cars that came, the dynamic grid follows the day.

:func:`run_slam_comparison` does the same on a day directory (``manifest.json`` as written by ``dyngrid
simulate parking-lot``):

1. the sessions joined with ``align="truepos"`` (:func:`dyngrid.sim.concat.concat_logs`: the true relative
   motion across each junction, our stand-in for the manual alignment);
2. each SLAM method on the joined log; trajectory error against TRUEPOS: ATE after an SE(2) alignment and the
   relative-pose metric of Kümmerle et al. (2009) on relations every ``relation_step`` metres of true travel;
3. on one method's trajectory (``map_from``, default graph), the maps SLAM holds at the end of each chosen
   session, from every scan up to then: the standard log-odds occupancy grid (*Probabilistic Robotics*
   Table 9.1, unbounded, and with octomap's clamping bounds), and the dynamic grid (rates learned by EM from
   the per-session corrected logs of the whole day, belief by forward filtering of the sessions up to that
   hour, :func:`dyngrid.hmm.learn.belief_at`);
4. agreement with that hour's truth, per parking spot the robot observed in that session
   (:func:`spot_verdicts`: does the map show a car there?), and per cell seen in that session against the
   session's ground-truth map warped into the SLAM frame by the ATE alignment.

Every SLAM result is written as it finishes (``OUT/slam/<method>.tum`` + ``<method>.json``) and reused by a
later call, so an interrupted comparison resumes with the method it had not finished.
"""

from __future__ import annotations

import json
import time
from pathlib import Path

import numpy as np

from dyngrid.errors import InputError, OptionError
from dyngrid.io.outputs import save_figure, write_text

METHODS = ("graph", "rbpf")


def true_relations(timestamps, true_poses, step: float = 1.0):
    """Relations δ*_ij between scans ``step`` metres of true travel apart (Kümmerle et al. 2009, Sec. V).

    Returns a :class:`dyngrid.io.relations.Relations` built from the ground truth itself (simulated data
    has it everywhere), pairing every scan with the first later one at least ``step`` [m] of path away.
    """
    from dyngrid.geometry import ominus
    from dyngrid.io.relations import Relations, seconds_to_us

    t = np.asarray(timestamps, dtype=np.float64)
    p = np.asarray(true_poses, dtype=np.float64)
    ok = np.isfinite(p[:, 0])
    t, p = t[ok], p[ok]
    if len(t) < 2:
        raise InputError("need at least two scans with TRUEPOS for relations", field="TRUEPOS")
    path = np.concatenate([[0.0], np.cumsum(np.hypot(np.diff(p[:, 0]), np.diff(p[:, 1])))])
    i = np.arange(len(t))
    j = np.searchsorted(path, path + step)
    keep = j < len(t)
    i, j = i[keep], j[keep]
    # one relation per step of travel (not one per scan): the scans of a standstill add nothing
    sel = np.concatenate([[True], np.diff(np.floor(path[i] / step)) > 0]) if len(i) else np.zeros(0, bool)
    i, j = i[sel], j[sel]
    delta = ominus(p[i], p[j])
    us1, us2 = seconds_to_us(t[i]), seconds_to_us(t[j])
    fmt = [f"{v:.6f}" for v in t]
    return Relations([fmt[a] for a in i], [fmt[b] for b in j], us1, us2, delta, source="TRUEPOS")


def _slam(method: str, log, particles: int, seed: int, progress):
    if method == "graph":
        from dyngrid.slam.graph import graph_slam

        res = graph_slam(log, progress=progress)
        return res.poses, dict(res.stats)
    if method == "rbpf":
        from dyngrid.slam.rbpf import RBPFOptions, rbpf_slam

        res = rbpf_slam(log, RBPFOptions(particles=particles), seed=seed, progress=progress)
        return res.poses, dict(res.stats)
    raise OptionError(f"unknown SLAM method {method!r}; use one of {', '.join(METHODS)}")


def _trajectory_errors(log, poses, relation_step):
    from dyngrid.metrics.ate import ate
    from dyngrid.metrics.relations import relation_error

    ok = np.isfinite(log.true_pose[:, 0])
    a = ate(log.timestamps[ok], poses[ok], log.timestamps[ok], log.true_pose[ok])
    rel = relation_error(log.timestamps, poses, true_relations(log.timestamps, log.true_pose, relation_step))
    return a, rel


def _session_of(name_or_hour: str, sessions) -> int:
    for k, s in enumerate(sessions):
        if name_or_hour == s["name"] or name_or_hour == s.get("start"):
            return k
    raise OptionError(f"no session named or starting at {name_or_hour!r}; sessions: "
                      + ", ".join(f"{s['name']} ({s.get('start', '?')})" for s in sessions))


def _cell_centres_world(grid_geometry, alignment) -> np.ndarray:
    """World points ``(H·W, 2)`` [m] of the cell centres of ``grid_geometry`` (SLAM frame), row-major;
    ``alignment`` ``(x, y, θ)`` maps SLAM-frame points into the world frame (the ATE's Umeyama fit)."""
    from dyngrid.geometry import oplus

    g = grid_geometry
    iy, ix = np.mgrid[0:g.height, 0:g.width]
    pts = np.column_stack([g.origin_x + (ix.ravel() + 0.5) * g.resolution,
                           g.origin_y + (iy.ravel() + 0.5) * g.resolution, np.zeros(ix.size)])
    return oplus(np.asarray(alignment, dtype=float)[None, :], pts)[:, :2]


def warp_truth(gt_map, grid_geometry, alignment) -> np.ndarray:
    """Ground-truth occupancy (H, W) bool of the cells of ``grid_geometry`` (SLAM frame).

    ``alignment`` ``(x, y, θ)`` maps SLAM-frame points into the ground truth's world frame (the ATE's
    Umeyama fit); each cell centre is looked up in ``gt_map`` (out of its bounds: free).
    """
    w = _cell_centres_world(grid_geometry, alignment)
    cx, cy = gt_map.world_to_cell(w)
    inb = gt_map.in_bounds(cx, cy)
    occ = np.zeros(len(w), dtype=bool)
    occ[inb] = gt_map.occupied_mask()[cy[inb], cx[inb]]
    return occ.reshape(grid_geometry.height, grid_geometry.width)


def spot_ids(grid_geometry, alignment, polygons) -> np.ndarray:
    """Index of the parking spot (``polygons``, world frame) each cell of ``grid_geometry`` (SLAM frame) lies
    in, −1 outside every spot; ``alignment`` maps SLAM-frame points into the world frame."""
    from matplotlib.path import Path as MPath

    w = _cell_centres_world(grid_geometry, alignment)
    ids = np.full(len(w), -1, dtype=np.int64)
    for k, poly in enumerate(polygons):
        ids[MPath(np.asarray(poly, float)).contains_points(w)] = k
    return ids.reshape(grid_geometry.height, grid_geometry.width)


def spot_verdicts(prob, ids, seen, n_spots: int, min_seen: int = 20, min_occupied: int = 5):
    """Per spot: observed (at least ``min_seen`` of its cells seen then) and shown occupied (at least
    ``min_occupied`` of its cells with belief > 0.5, i.e. half a metre of car outline at 0.1 m).

    The verdict the paper's Fig. 6 asks of a map — is there a car in this spot now? — and, unlike a per-cell
    comparison, robust to the few cells of misalignment a SLAM trajectory leaves.
    """
    occ = np.nan_to_num(np.asarray(prob, dtype=float), nan=0.0) > 0.5
    inside = ids >= 0
    n_seen = np.bincount(ids[inside & seen], minlength=n_spots)
    n_occ = np.bincount(ids[inside & occ], minlength=n_spots)
    return n_seen >= min_seen, n_occ >= min_occupied


def run_slam_comparison(data_dir, out, *, methods=METHODS, particles: int = 30, seed: int = 0,
                        map_from: str | None = None, at=("09:00", "18:00"), relation_step: float = 1.0,
                        progress=None) -> dict:
    """Sec. 6.1 on a day directory; returns the summary also written to ``OUT/slam/summary.json``.

    Parameters
    ----------
    data_dir : str or Path
        Day directory (``manifest.json`` with sessions, their logs with TRUEPOS and ground-truth maps).
    out : str or Path
        Results directory; everything goes to ``OUT/slam/``.
    methods : iterable of {"graph", "rbpf"}
    particles : int
        RBPF particles (GMapping's 30 by default).
    seed : int
        RBPF seed.
    map_from : str, optional
        Method whose trajectory the maps are built on (default: the first of ``methods``).
    at : iterable of str
        Sessions (names or start times ``HH:MM``) at whose end the maps are compared (the paper: 9 am, 6 pm).
    relation_step : float
        Spacing [m] of the ground-truth relations of the relative-pose metric.
    progress : callable, optional
        Called with one line of text per stage.
    """

    from dyngrid.experiments.prepare import read_day
    from dyngrid.io.carmen import read_scanlog
    from dyngrid.io.tum import read_tum, write_tum
    from dyngrid.sim.concat import concat_logs

    say = progress or (lambda _m: None)
    methods = tuple(methods)
    for m in methods:
        if m not in METHODS:
            raise OptionError(f"unknown SLAM method {m!r}; use one of {', '.join(METHODS)}")
    if not methods:
        raise OptionError("give at least one SLAM method")
    map_from = map_from or methods[0]
    if map_from not in methods:
        raise OptionError(f"map_from={map_from!r} is not among the methods run ({', '.join(methods)})")
    if particles < 1:
        raise OptionError(f"particles must be >= 1, got {particles}")
    doc, day, sha = read_day(data_dir)
    data = Path(data_dir)
    sessions = doc["sessions"]
    chosen = [_session_of(a, sessions) for a in at]
    for k in chosen:
        if not sessions[k].get("map"):
            raise InputError(f"session {sessions[k]['name']} has no ground-truth map", data / "manifest.json",
                             field=f"sessions[{k}].map")
    res_dir = Path(out) / "slam"
    res_dir.mkdir(parents=True, exist_ok=True)
    joined = res_dir / "all_sessions_aligned.log"
    stamp = res_dir / "input.json"
    same_day = stamp.exists() and json.loads(stamp.read_text()).get("manifest_sha256") == sha
    if not same_day:
        for m in METHODS:  # results of another day are not results of this one
            for ext in (".tum", ".json"):
                (res_dir / f"{m}{ext}").unlink(missing_ok=True)
    if not (same_day and joined.exists()):  # the joined log is rebuilt identically when only it is missing
        concat_logs([s.log for s in day], joined, align="truepos")
        write_text(stamp, json.dumps({"manifest_sha256": sha, "data": str(data.resolve())}) + "\n")
    log = read_scanlog(joined)
    if log.true_pose is None:
        raise InputError("the sessions have no TRUEPOS lines: the comparison needs the ground truth", joined)
    say(f"{len(day)} sessions joined (true junction motion kept): {len(log)} scans -> {joined}")

    summary = {"data": str(data), "manifest_sha256": sha, "scans": len(log), "methods": {}}
    traj = {}
    for m in methods:
        tum, meta = res_dir / f"{m}.tum", res_dir / f"{m}.json"
        if tum.exists() and meta.exists():
            _, poses = read_tum(tum)
            info = json.loads(meta.read_text())
            say(f"{m}: finished before, reusing {tum}")
        else:
            say(f"{m}: running on {len(log)} scans" + (f" with {particles} particles" if m == "rbpf" else ""))
            t0 = time.perf_counter()
            poses, stats = _slam(m, log, particles, seed,
                                 lambda d, n, m=m: say(f"  {m}: {d}/{n} scans, {time.perf_counter() - t0:.0f} s"))
            wall = time.perf_counter() - t0
            a, rel = _trajectory_errors(log, poses, relation_step)
            info = {"method": m, "wall_s": wall, "log_duration_s": float(log.timestamps[-1] - log.timestamps[0]),
                    "ate": a.as_dict(), "relations": rel.as_dict(),
                    "stats": {k: (float(v) if isinstance(v, (float, np.floating)) else v) for k, v in stats.items()},
                    "particles": particles if m == "rbpf" else None, "seed": seed if m == "rbpf" else None}
            write_tum(tum, log.timestamps, poses, header=f"dyngrid slam --method {m} (Sec. 6.1 comparison)")
            write_text(meta, json.dumps(info, indent=1) + "\n")
            say(f"{m}: {wall:.0f} s; ATE rmse {a.rmse:.3f} m; relations {rel.trans_mean:.3f} ± {rel.trans_std:.3f} m")
        traj[m] = np.asarray(poses, dtype=float)
        summary["methods"][m] = info
    odo_a, odo_rel = _trajectory_errors(log, log.odom, relation_step)
    summary["odometry"] = {"ate": odo_a.as_dict(), "relations": odo_rel.as_dict()}

    # the sessions' own logs (their clocks: the joined log's time is shifted) and their scans in the joined log
    session_logs = [read_scanlog(s.log) for s in day]
    ends = np.cumsum([len(sl) for sl in session_logs])
    if ends[-1] != len(log):
        raise InputError(f"the joined log has {len(log)} scans, the sessions {int(ends[-1])}", joined)
    bounds = list(zip(np.r_[0, ends[:-1]].tolist(), ends.tolist()))

    # ---- maps as SLAM would hold them: standard occupancy grids and the dynamic grid, on the trajectory of
    # ``map_from`` and, as a control that separates the representation from the SLAM errors, on the truth
    summary["maps"] = []
    figure = None
    for label in (map_from, "truepos"):
        if label == "truepos":
            poses, alignment = np.asarray(log.true_pose, dtype=float), np.zeros(3)
            if not np.isfinite(poses).all():
                say("truepos control skipped: not every scan has a TRUEPOS pose")
                continue
        else:
            poses, alignment = traj[label], summary["methods"][label]["ate"]["alignment"]
        maps, panels, gm_day = _maps_on(label, poses, alignment, log, session_logs, bounds, doc, data, sessions,
                                        chosen, res_dir, say)
        summary["maps"].append(maps)
        if figure is None:
            figure = (panels, gm_day, alignment)
    write_text(res_dir / "summary.json", json.dumps(summary, indent=1) + "\n")
    _figure(res_dir / "fig6.png", log, traj, figure[1], figure[0], figure[2])
    _markdown(res_dir / "slam.md", summary)
    say(f"-> {res_dir / 'slam.md'}, {res_dir / 'fig6.png'}")
    return summary


def _maps_on(label, poses, alignment, log, session_logs, bounds, doc, data, sessions, chosen, res_dir, say):
    """The maps of one trajectory at the end of each chosen session, scored against the truth."""
    from dataclasses import replace

    from dyngrid.grid.traversal import GridGeometry
    from dyngrid.hmm.dynamic_grid import from_learn_result
    from dyngrid.hmm.learn import LearnOptions, belief_at, learn_rates
    from dyngrid.hmm.observations import collect_observations
    from dyngrid.io.mapserver import load_map, save_map
    from dyngrid.mapping.occupancy import MappingOptions, build_occupancy_map

    resolution = float(doc.get("resolution", 0.1))
    corrected = replace(log, pose=poses)
    mopt = {"resolution": resolution, "max_range": log.laser.max_range}
    gm_day = build_occupancy_map(corrected, "pose", MappingOptions(**mopt))
    save_map(gm_day, res_dir / f"occupancy_{label}.yaml", mode="scale")
    geom = GridGeometry.of(gm_day)
    # per-session corrected logs with their own clocks (the joined log's time is shifted)
    parts = [replace(sl, pose=poses[lo:hi]) for sl, (lo, hi) in zip(session_logs, bounds)]
    obs = collect_observations(parts, geom, poses="pose")
    opt = LearnOptions(method="em")
    lr = learn_rates(obs, opt, gm_day.prob)
    dg = from_learn_result(lr, geom, opt, origin=gm_day.origin)
    dg.save(res_dir / f"dynamic_{label}.npz")
    spots = spot_ids(geom, alignment, doc["spots"]["polygons"]) if "spots" in doc else None
    rec_cell = np.repeat(np.arange(geom.num_cells), np.diff(obs.cell_offsets))
    rec_sess = obs.scan_session[obs.scan]
    rows, panels = [], []
    for k in chosen:
        s = sessions[k]
        t_end = obs.sessions[k].t_end
        later = [j for j in range(len(sessions)) if j > k]
        # cells not observed by then are unknown to the dynamic grid too (as to the standard grids)
        b = belief_at(obs.without(later) if later else obs, lr, t_end, unseen=np.nan).reshape(geom.height,
                                                                                               geom.width)
        # the standard grids SLAM holds at that hour: every scan up to the end of this session integrated,
        # by Probabilistic Robotics' Table 9.1 (unbounded log-odds) and with octomap's clamping bounds
        upto = corrected.subset(slice(0, bounds[k][1]))
        grids = {"dynamic": b,
                 "standard": build_occupancy_map(upto, "pose", MappingOptions(**mopt, l_min=-1e6, l_max=1e6),
                                                 geometry=geom).prob,
                 "clamped": build_occupancy_map(upto, "pose", MappingOptions(**mopt), geometry=geom).prob}
        truth = warp_truth(load_map(data / s["map"]), geom, alignment)
        seen_now = np.zeros(geom.num_cells, dtype=bool)
        seen_now[rec_cell[rec_sess == k]] = True
        seen_now = seen_now.reshape(geom.height, geom.width)
        row = {"session": s["name"], "start": s.get("start")}
        if spots is not None:
            truth_spots = np.asarray(doc["spots"]["occupancy"][k], dtype=bool)
            for g, prob in grids.items():
                observed, shown = spot_verdicts(prob, spots, seen_now, len(truth_spots))
                o = observed
                row["spots_observed"] = int(o.sum())
                row["spots_occupied"] = int((truth_spots & o).sum())
                row[f"spots_{g}_correct"] = float((shown[o] == truth_spots[o]).mean()) if o.any() else None
                row[f"spots_{g}_missed_cars"] = int((truth_spots & ~shown & o).sum())
                row[f"spots_{g}_ghost_cars"] = int((~truth_spots & shown & o).sum())
        mask = seen_now
        occ = truth[mask]
        row["cells_seen"] = int(mask.sum())
        for g, prob in grids.items():
            said = (np.nan_to_num(prob, nan=0.5) > 0.5)[mask]
            row[f"cells_{g}_correct"] = float((said == occ).mean())
        rows.append(row)
        panels.append((s, truth, grids, seen_now))
        say(f"{label} trajectory, {s['name']}: spots judged right — dynamic {row.get('spots_dynamic_correct') or float('nan'):.3f}, "
            f"standard {row.get('spots_standard_correct') or float('nan'):.3f}, clamped "
            f"{row.get('spots_clamped_correct') or float('nan'):.3f} of {row.get('spots_observed', 0)} observed")
    return {"from": label, "resolution": resolution, "rows": rows}, panels, gm_day


def _figure(path, log, traj, gm_day, panels, alignment) -> None:
    """Figs. 5–6 in one picture: the trajectories (top left) and the whole day's grid; then one row per chosen
    session as the rows of the paper's Fig. 6: the ground truth, the dynamic grid's belief and the standard
    grids at the end of that session (grey: not observed by then)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from dyngrid.geometry import inverse, oplus

    ext = gm_day.extent
    n = len(panels)
    fig, axes = plt.subplots(n + 1, 4, figsize=(16, 4.4 * (n + 1)), dpi=90)
    ax = axes[0, 0]
    ok = np.isfinite(log.true_pose[:, 0])
    truth_slam = oplus(inverse(np.asarray(alignment))[None, :], log.true_pose[ok])
    ax.plot(truth_slam[:, 0], truth_slam[:, 1], color="k", lw=0.6, label="ground truth")
    colors = {"graph": "tab:blue", "rbpf": "tab:orange"}
    for m, p in traj.items():
        ax.plot(p[:, 0], p[:, 1], color=colors.get(m, "tab:green"), lw=0.5, label=f"{m} SLAM")
    ax.set_aspect("equal")
    ax.set_xlim(ext[0], ext[1])
    ax.set_ylim(ext[2], ext[3])
    ax.legend(fontsize=7, loc="upper right")
    ax.set_title("the day as one run: trajectories (SLAM frame)", fontsize=9)
    grey = plt.get_cmap("gray_r").with_extremes(bad="0.8")
    axes[0, 1].imshow(gm_day.prob, cmap=grey, vmin=0, vmax=1, origin="lower", extent=ext, interpolation="nearest")
    axes[0, 1].set_title("standard occupancy grid of the whole day", fontsize=9)
    axes[0, 2].axis("off")
    axes[0, 3].axis("off")
    titles = {"dynamic": "dynamic grid", "standard": "standard grid (PR Table 9.1)",
              "clamped": "standard grid, clamped log-odds"}
    for r, (s, truth, grids, seen) in enumerate(panels, start=1):
        when = s.get("start", s["name"])
        imgs = [(truth.astype(float), f"ground truth {when}")]
        imgs += [(np.where(np.isfinite(g), g, np.nan), f"{titles[k]} at {when}") for k, g in grids.items()]
        for c, (img, title) in enumerate(imgs):
            axes[r, c].imshow(img, cmap=grey, vmin=0, vmax=1, origin="lower", extent=ext, interpolation="nearest")
            axes[r, c].set_title(title, fontsize=9)
    # the lot, not the rays that leave it: the ground-truth obstacles and the trajectory, 3 m around
    occ = np.zeros_like(panels[0][1]) if panels else None
    for _, truth, _, _ in panels:
        occ = occ | truth
    iy, ix = np.nonzero(occ) if occ is not None and occ.any() else (np.array([0]), np.array([0]))
    res = (ext[1] - ext[0]) / gm_day.width
    xs = np.r_[ext[0] + ix * res, truth_slam[:, 0]]
    ys = np.r_[ext[2] + iy * res, truth_slam[:, 1]]
    box = (xs.min() - 3, xs.max() + 3, ys.min() - 3, ys.max() + 3)
    for a in axes.ravel():
        a.tick_params(labelsize=7)
        if a.axison:
            a.set_xlim(box[0], box[1])
            a.set_ylim(box[2], box[3])
    fig.tight_layout()
    save_figure(fig, path)
    plt.close(fig)


def _markdown(path, summary) -> None:
    lines = ["# SLAM over the whole day (Tipaldi et al. 2013, Sec. 6.1)", "",
             f"{summary['scans']} scans, the sessions joined with the true junction motion.", "",
             "| method | ATE RMSE [m] | relations trans. [m] | relations rot. [deg] | time [s] |",
             "|---|---|---|---|---|"]
    for m, info in summary["methods"].items():
        a, r = info["ate"], info["relations"]
        lines.append(f"| {m} | {a['rmse']:.3f} | {r['trans_mean']:.3f} ± {r['trans_std']:.3f} | "
                     f"{r['rot_mean']:.2f} ± {r['rot_std']:.2f} | {info['wall_s']:.0f} |")
    o = summary["odometry"]
    lines.append(f"| odometry | {o['ate']['rmse']:.3f} | {o['relations']['trans_mean']:.3f} ± "
                 f"{o['relations']['trans_std']:.3f} | {o['relations']['rot_mean']:.2f} ± "
                 f"{o['relations']['rot_std']:.2f} | |")
    lines += ["", ("Maps at the end of each session, from every scan up to then, on a SLAM trajectory and, as a "
                   "control, on the true one. Per parking spot the robot observed in that session (at least 20 of "
                   "its cells seen), the map *shows a car* when at least 5 of its cells have belief > 0.5; "
                   "against that hour's truth. *dynamic*: the dynamic grid's belief; *standard*: log-odds "
                   "occupancy grid (Probabilistic Robotics Table 9.1); *clamped*: the same with octomap's "
                   "bounds (P in [0.12, 0.97]). Grids at 0.1 m."), "",
              ("| trajectory | session | spots observed (with a car) | judged right: dynamic / standard / clamped "
               "| cars missed: dyn / std / clamped | ghost cars: dyn / std / clamped |"),
              "|---|---|---|---|---|---|"]

    def f(v):
        return "–" if v is None else (f"{v:.2f}" if isinstance(v, float) else str(v))

    def trio(r, key):
        return " / ".join(f(r.get(f"spots_{g}_{key}")) for g in ("dynamic", "standard", "clamped"))

    for mp in summary["maps"]:
        for r in mp["rows"]:
            lines.append(f"| {mp['from']} | {r['session']} | {r.get('spots_observed', 0)} ({r.get('spots_occupied', 0)}) | "
                         f"{trio(r, 'correct')} | {trio(r, 'missed_cars')} | {trio(r, 'ghost_cars')} |")
    write_text(Path(path), "\n".join(lines) + "\n")

"""dyngrid and the Nav2 AMCL core side by side on real logs, each with its own defaults.

For every real log of the data directory (Intel lab, Freiburg 079: raw odometry in ``*.clf.bz2``, the
corrected poses in ``*-corrected.log.gz``, the relations in ``*.relations``):

* the map: ``dyngrid map`` of the corrected log (0.05 m), written as YAML + PGM and read back as
  ``localize --map`` reads it, the same map for both filters;
* **tracking** from the corrected pose of the first corrected scan, one run per seed and filter:

  - dyngrid: :func:`dyngrid.pf.defaults.default_mcl` — the defaults of ``dyngrid localize``;
  - Nav2 AMCL core (PyPI ``amcl``): Nav2's defaults (α1..α4 = 0.2, 500–2000 particles, beam model with
    max_beams 60, z_hit 0.5, z_short 0.05, z_max 0.05, z_rand 0.5, σ_hit 0.2, λ_short 0.1, initial
    covariance 0.25, 0.25, (π/12)²), a filter update after 0.25 m or 0.2 rad of odometry, in between the last
    estimate moved by odometry (what the Nav2 node's map → odom transform gives);

  - dyngrid with the likelihood field (Nav2's default model) in place of the Blake–Zisserman beam model;

  errors against the corrected poses (RMSE, max; *lost* = an error above 1 m at some scan), the relations
  error of ``dyngrid evaluate`` (Kümmerle et al. 2009), wall and CPU time per filter update;
* **speed**: both filters with a fixed particle count (500 and 10,000; AMCL: min = max), the first
  ``--speed-scans`` scans, ``--speed-seeds`` runs each, the two filters alternating;
* **global localization** (dyngrid only; the ``amcl`` package has no uniform start): defaults with
  ``--mode global``, the first ``--global-scans`` scans; converged (the paper's test) and success (final error
  within 1 m and 0.5 rad).

Every run is written to the JSON as it finishes; a rerun skips the runs already there (``--fresh`` starts
over).  Usage::

    python benchmarks/real_logs.py [--data-dir ../shared/data] [--seeds 10] [--global-seeds 10]
                                   [--out benchmarks/results/real_logs.json] [--plot docs/img/real_logs.png]
"""

from __future__ import annotations

import argparse
import json
import math
import os
import platform
import sys
import time
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
LOGS = {"intel": ("intel-lab", "intel.clf.bz2", "intel-corrected.log.gz", "intel.relations"),
        "fr079": ("fr079", "fr079.clf.bz2", "fr079-corrected.log.gz", "fr079.relations")}
NAV2 = {"alphas": (0.2, 0.2, 0.2, 0.2, 0.2), "min_particles": 500, "max_particles": 2000, "max_beams": 60,
        "z_hit": 0.5, "z_short": 0.05, "z_max": 0.05, "z_rand": 0.5, "sigma_hit": 0.2, "lambda_short": 0.1,
        "init_cov": (0.25, 0.25, (math.pi / 12) ** 2), "update_min_d": 0.25, "update_min_a": 0.2,
        "recovery_alpha_slow": 0.0, "recovery_alpha_fast": 0.0}


def scenario(data_dir: Path, name: str) -> dict:
    from dyngrid.io.carmen import read_scanlog
    from dyngrid.io.relations import read_relations
    from dyngrid.mapping.occupancy import MappingOptions, build_occupancy_map
    from dyngrid.io.reference import load_reference

    sub, raw, corrected, rel = LOGS[name]
    d = data_dir / sub
    cor = read_scanlog(d / corrected)
    gm = build_occupancy_map(cor, "pose", MappingOptions(resolution=0.05))
    # the map as `dyngrid map` writes it (YAML + PGM) and `localize --map` reads it back
    import tempfile

    from dyngrid.io.mapserver import load_map, save_map

    with tempfile.TemporaryDirectory() as tmp:
        save_map(gm, Path(tmp) / f"{name}.yaml")
        gm = load_map(Path(tmp) / f"{name}.yaml")
    log = read_scanlog(d / raw)
    ref = load_reference(d / corrected, log)
    start = int(np.flatnonzero(np.isfinite(ref).all(axis=1))[0])
    return {"name": name, "map": gm, "log": log, "ref": ref, "start": start,
            "relations": read_relations(d / rel)}


def _errors(poses, ref) -> dict:
    have = np.isfinite(ref).all(axis=1)
    d = np.hypot(poses[have, 0] - ref[have, 0], poses[have, 1] - ref[have, 1])
    return {"rmse_m": float(np.sqrt(np.mean(d ** 2))), "max_error_m": float(d.max()),
            "lost": bool(d.max() > 1.0), "reference_poses": int(have.sum())}


def _relations(times, poses, relations) -> float | None:
    from dyngrid.errors import InputError
    from dyngrid.metrics.relations import relation_error

    try:
        return relation_error(times, poses, relations).trans_mean
    except InputError:
        return None


def run_dyngrid(scn, seed: int, *, particles: int | None = None, mode: str = "tracking",
                stop: int | None = None, sensor: str = "bz") -> dict:
    from dyngrid.pf.defaults import default_mcl
    from dyngrid.pf.runner import run_localizer

    log, ref, start = scn["log"], scn["ref"], scn["start"]
    loc, idx = default_mcl(scn["map"], log.laser, np.random.default_rng(seed), particles=particles, mode=mode,
                           sensor=sensor, odom=log.odom)
    t0 = time.perf_counter()
    res = run_localizer(loc, log, mode=mode, init_pose=ref[start] if mode == "tracking" else None,
                        reference=ref, start=start, stop=stop, beam_index=idx)
    s = res.stats
    out = {"wall_s": time.perf_counter() - t0, "updates": s["updates"], "update_ms_median": s["update_ms_median"],
           "update_cpu_ms_median": s["update_cpu_ms_median"], "particles_mean": s.get("particles_mean")}
    if mode == "tracking":
        out.update(_errors(res.poses, ref[start:stop]))
        out["relations_trans_m"] = _relations(res.timestamps, res.poses, scn["relations"])
    else:
        out.update({"converged": s["converged"], "success": s["success"], "final_error_m": s["final_error_m"],
                    "convergence_time_s": s["convergence_time"]})
    return out


def _amcl_grid(gridmap):
    import amcl

    data = np.full(gridmap.shape, -1, dtype=np.int64)
    data[gridmap.free_mask()] = 0
    data[gridmap.occupied_mask()] = 100
    return amcl.create_occupancy_grid_from_list(data.tolist(), gridmap.resolution, gridmap.origin[0],
                                                gridmap.origin[1])


def run_amcl(scn, seed: int, *, particles: int | None = None, stop: int | None = None, grid=None) -> dict:
    """Nav2 AMCL core as the Nav2 node drives it (module docstring).  ``amcl`` seeds its own generator;
    ``seed`` only labels the run (repeated runs differ through the package's own clock seed)."""
    import amcl

    from dyngrid.geometry import ominus, oplus

    log, ref, start = scn["log"], scn["ref"], scn["start"]
    stop = len(log) if stop is None else min(stop, len(log))
    lo, hi = (NAV2["min_particles"], NAV2["max_particles"]) if particles is None else (particles, particles)
    loc = amcl.AMCL(lo, hi, NAV2["recovery_alpha_slow"], NAV2["recovery_alpha_fast"],
                    amcl.MotionParameters(*NAV2["alphas"]),
                    amcl.LaserParameters(NAV2["z_hit"], NAV2["z_short"], NAV2["z_max"], NAV2["z_rand"],
                                         NAV2["sigma_hit"], NAV2["lambda_short"], 0.0, NAV2["max_beams"]),
                    "differential")
    loc.set_map(grid if grid is not None else _amcl_grid(scn["map"]))
    loc.set_initial_pose(amcl.Vector3D(*map(float, ref[start])), amcl.create_diagonal_covariance(*NAV2["init_cov"]))
    loc.set_laser_pose(amcl.Vector3D(*map(float, log.laser.offset)))
    angles = log.laser.angles
    poses = np.empty((stop - start, 3))
    ms, cpu = [], []
    last_odom, est = None, None
    t_all = time.perf_counter()
    for k, i in enumerate(range(start, stop)):
        od = log.odom[i]
        if last_odom is None or (math.hypot(od[0] - last_odom[0], od[1] - last_odom[1]) >= NAV2["update_min_d"]
                                 or abs(math.remainder(od[2] - last_odom[2], 2 * math.pi)) >= NAV2["update_min_a"]):
            scan = amcl.create_laser_scan_from_list(np.column_stack([log.ranges[i], angles]).tolist(),
                                                    log.laser.max_range)
            t0, c0 = time.perf_counter(), time.process_time()
            loc.update(scan, amcl.Vector3D(*map(float, od)))
            p = loc.get_pose_mean()
            ms.append((time.perf_counter() - t0) * 1e3)
            cpu.append((time.process_time() - c0) * 1e3)
            est, last_odom = np.array([p.x, p.y, p.theta]), od.copy()
        poses[k] = oplus(est, ominus(last_odom, od))
    out = {"wall_s": time.perf_counter() - t_all, "updates": len(ms),
           "update_ms_median": float(np.median(ms[1:])), "update_cpu_ms_median": float(np.median(cpu[1:]))}
    out.update(_errors(poses, ref[start:stop]))
    out["relations_trans_m"] = _relations(log.timestamps[start:stop], poses, scn["relations"])
    return out


def _summary(runs: list[dict], keys) -> dict:
    out = {"n": len(runs)}
    for k in keys:
        v = np.array([r[k] for r in runs if r.get(k) is not None], dtype=float)
        if v.size:
            out[k] = {"median": float(np.median(v)), "min": float(v.min()), "max": float(v.max())}
    if runs and "lost" in runs[0]:
        out["lost"] = int(sum(r["lost"] for r in runs))
    if runs and "success" in runs[0]:
        out["success"] = int(sum(r["success"] for r in runs))
        out["converged"] = int(sum(r["converged"] for r in runs))
    return out


def summarise(res: dict) -> dict:
    table = {}
    for name in LOGS:
        runs = res["runs"].get(name, {})
        row = {}
        kinds = sorted({k.split("/")[0] for k in runs})
        for kind in [k for k in kinds if k.endswith("_tracking") or "_speed" in k]:
            rs = [v for k, v in runs.items() if k.startswith(kind + "/")]
            if rs:
                row[kind] = _summary(rs, ("rmse_m", "max_error_m", "relations_trans_m", "update_ms_median",
                                          "update_cpu_ms_median"))
        rs = [v for k, v in runs.items() if k.startswith("dyngrid_global/")]
        if rs:
            row["dyngrid_global"] = _summary(rs, ("final_error_m", "convergence_time_s", "update_ms_median"))
        d, a = row.get("dyngrid_tracking"), row.get("amcl_tracking")
        if d and a and "rmse_m" in d and "rmse_m" in a:
            row["rmse_ratio_median"] = d["rmse_m"]["median"] / a["rmse_m"]["median"]
        for kind in kinds:
            if kind.startswith("dyngrid_speed") and "amcl" + kind[len("dyngrid"):] in row:
                d, a = row[kind], row["amcl" + kind[len("dyngrid"):]]
                n = kind[len("dyngrid_speed"):]
                row[f"speedup_wall_{n}"] = a["update_ms_median"]["median"] / d["update_ms_median"]["median"]
                row[f"speedup_cpu_{n}"] = a["update_cpu_ms_median"]["median"] / d["update_cpu_ms_median"]["median"]
        table[name] = row
    return table


def _cell(row, kind, key, fmt="{:.3f}"):
    st = row.get(kind, {}).get(key)
    if not st:
        return "—"
    return (fmt + " (" + fmt + "–" + fmt + ")").format(st["median"], st["min"], st["max"])


def table(res: dict) -> str:
    """The summary as markdown: medians (ranges) over the runs."""
    out = ["| log | filter | runs | lost | RMSE [m] | max error [m] | relations [m] |",
           "|---|---|---|---|---|---|---|"]
    for name, row in res["summary"].items():
        for kind, label in (("dyngrid_tracking", "dyngrid defaults"), ("dyngrid_lf_tracking", "dyngrid, likelihood field"),
                            ("amcl_tracking", "Nav2 AMCL defaults")):
            if kind in row:
                r = row[kind]
                out.append(f"| {name} | {label} | {r['n']} | {r.get('lost', '—')} | {_cell(row, kind, 'rmse_m')} | "
                           f"{_cell(row, kind, 'max_error_m', '{:.2f}')} | {_cell(row, kind, 'relations_trans_m')} |")
    out += ["", "| log | particles | dyngrid ms / update | AMCL ms / update | speed-up wall | speed-up CPU |",
            "|---|---|---|---|---|---|"]  # the speed runs (the tracking runs ran side by side, several at once)
    for name, row in res["summary"].items():
        for kind in sorted((k for k in row if k.startswith("dyngrid_speed") and k[13:].isdigit()),
                           key=lambda k: int(k[13:])):
            n = kind[len("dyngrid_speed"):]
            if f"speedup_wall_{n}" in row:
                out.append(f"| {name} | {int(n):,} | {_cell(row, kind, 'update_ms_median', '{:.2f}')} | "
                           f"{_cell(row, 'amcl_speed' + n, 'update_ms_median', '{:.2f}')} | "
                           f"{row[f'speedup_wall_{n}']:.1f}x | {row[f'speedup_cpu_{n}']:.1f}x |")
    out += ["", "| log | global runs | converged | success | final error [m] |", "|---|---|---|---|---|"]
    for name, row in res["summary"].items():
        if "dyngrid_global" in row:
            g = row["dyngrid_global"]
            out.append(f"| {name} | {g['n']} | {g['converged']} | {g['success']} | "
                       f"{_cell(row, 'dyngrid_global', 'final_error_m', '{:.2f}')} |")
    return "\n".join(out)


def plot(res: dict, path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, 2, figsize=(10, 3.6), constrained_layout=True)
    for j, (name, runs) in enumerate(res["runs"].items()):
        for off, kind, colour in ((-0.15, "dyngrid_tracking", "tab:blue"), (0.15, "amcl_tracking", "tab:orange")):
            rs = [v for k, v in runs.items() if k.startswith(kind + "/")]
            if not rs:
                continue
            axes[0].scatter(np.full(len(rs), j + off), [r["rmse_m"] for r in rs], s=14, color=colour,
                            label=kind.split("_")[0] if j == 0 else None)
        for k, n in enumerate(("500", "10000")):
            for off, tool, colour in ((-0.15, "dyngrid", "tab:blue"), (0.15, "amcl", "tab:orange")):
                rs = [v for key, v in runs.items() if key.startswith(f"{tool}_speed{n}/")]
                axes[1].scatter(np.full(len(rs), 2 * j + k + off), [r["update_ms_median"] for r in rs], s=14,
                                color=colour)
    names = list(res["runs"])
    axes[1].set_xticks(range(2 * len(names)), [f"{nm}\n{n} p." for nm in names for n in ("500", "10,000")])
    for ax, title in zip(axes, ("tracking RMSE [m] (log scale)", "median wall time per update [ms]")):
        if ax is axes[0]:
            ax.set_xticks(range(len(names)), names)
        ax.set_yscale("log")
        ax.set_title(title)
        ax.grid(alpha=0.3)
    axes[0].axhline(1.0, color="grey", lw=0.8, ls="--")
    axes[0].legend()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)
    plt.close(fig)


def _save(res: dict, path: Path) -> None:
    res["summary"] = summarise(res)
    tmp = path.with_suffix(".json.tmp")
    tmp.write_text(json.dumps(res, indent=1))
    os.replace(tmp, path)


def main(argv=None) -> int:
    from dyngrid.pf.bench import find_data_dir

    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--data-dir", default=None, help="folder with intel-lab/ and fr079/ (default: $DYNGRID_DATA "
                                                     "or ../shared/data)")
    ap.add_argument("--logs", default=",".join(LOGS))
    ap.add_argument("--seeds", type=int, default=10)
    ap.add_argument("--global-seeds", type=int, default=10)
    ap.add_argument("--lf-seeds", type=int, default=3, help="tracking runs of dyngrid with the likelihood field")
    ap.add_argument("--global-scans", type=int, default=2000, help="scans of each global run (from the start)")
    ap.add_argument("--global-particles", type=int, default=None, help="default: dyngrid's global default")
    ap.add_argument("--speed-scans", type=int, default=300, help="scans of each speed run (from the start)")
    ap.add_argument("--speed-particles", default="500,10000", help="fixed particle counts of the speed runs")
    ap.add_argument("--speed-seeds", type=int, default=3)
    ap.add_argument("--only", default=None, help="comma list: run only these kinds (tracking, speed, global)")
    ap.add_argument("--skip", default="", help="comma list of run kinds to skip (dyngrid, amcl, lf, tracking, global, speed)")
    ap.add_argument("--out", default=str(HERE / "results" / "real_logs.json"))
    ap.add_argument("--plot", default=str(HERE.parent / "docs" / "img" / "real_logs.png"))
    ap.add_argument("--fresh", action="store_true", help="ignore the runs already in --out")
    ap.add_argument("--merge", default="", help="comma list of result files whose runs join --out's (runs made "
                                                "in several processes)")
    ap.add_argument("--table", action="store_true", help="print the markdown table of --out and stop")
    a = ap.parse_args(argv)
    data = Path(a.data_dir) if a.data_dir else find_data_dir()
    if data is None or not data.exists():
        print("real_logs: no data directory (give --data-dir or set DYNGRID_DATA)", file=sys.stderr)
        return 2
    out = Path(a.out)
    res = {"runs": {}}
    if out.exists() and not a.fresh:
        res = json.loads(out.read_text())
    for extra in filter(None, a.merge.split(",")):
        for name, runs in json.loads(Path(extra).read_text())["runs"].items():
            res["runs"].setdefault(name, {}).update(runs)
    if a.table:
        res["summary"] = summarise(res)
        print(table(res))
        return 0
    skip = set(filter(None, a.skip.split(",")))
    if a.only:
        only = set(a.only.split(","))
        skip |= {"tracking", "speed", "global"} - only
    try:
        from importlib.metadata import version

        amcl_version = version("amcl")
    except Exception:
        amcl_version = None
        skip.add("amcl")
    res.update({"benchmark": "real_logs", "data_dir": str(data),
                "settings": {k: getattr(a, k) for k in ("seeds", "global_seeds", "global_scans", "global_particles",
                                                      "speed_scans", "speed_particles", "speed_seeds", "lf_seeds")}, "nav2_defaults": NAV2, "amcl": amcl_version,
                "machine": {"cpus": os.cpu_count(), "platform": platform.platform(),
                            "python": platform.python_version()}})
    for name in a.logs.split(","):
        scn = scenario(data, name)
        runs = res["runs"].setdefault(name, {})
        grid = None
        jobs = [] if {"dyngrid", "tracking"} & skip else [("dyngrid_tracking", s, lambda s: run_dyngrid(scn, s))
                                                          for s in range(a.seeds)]
        if not {"dyngrid", "tracking", "lf"} & skip:
            jobs += [("dyngrid_lf_tracking", s, lambda s: run_dyngrid(scn, s, sensor="likelihood-field"))
                     for s in range(a.lf_seeds)]
        if "amcl" not in skip:
            grid = _amcl_grid(scn["map"])
            if "tracking" not in skip:
                jobs += [("amcl_tracking", s, lambda s: run_amcl(scn, s, grid=grid)) for s in range(a.seeds)]
        if "speed" not in skip:
            stop = scn["start"] + a.speed_scans
            for n in map(int, a.speed_particles.split(",")):
                # the two filters alternate, seed by seed, so that both see the same load on the machine
                for seed in range(a.speed_seeds):
                    if "dyngrid" not in skip:
                        jobs.append((f"dyngrid_speed{n}", seed,
                                     lambda s, n=n: run_dyngrid(scn, s, particles=n, stop=stop)))
                    if "amcl" not in skip:
                        jobs.append((f"amcl_speed{n}", seed,
                                     lambda s, n=n: run_amcl(scn, s, particles=n, stop=stop, grid=grid)))
        if "global" not in skip and "dyngrid" not in skip:
            stop = scn["start"] + a.global_scans
            jobs += [("dyngrid_global", s, lambda s: run_dyngrid(scn, s, particles=a.global_particles,
                                                                mode="global", stop=stop))
                     for s in range(a.global_seeds)]
        for kind, seed, fn in jobs:
            key = f"{kind}/{seed}"
            if key in runs:
                continue
            r = fn(seed)
            runs[key] = r
            _save(res, out)
            brief = ", ".join(f"{k} {r[k]:.3f}" if isinstance(r[k], float) else f"{k} {r[k]}"
                              for k in ("rmse_m", "max_error_m", "lost", "converged", "success", "final_error_m",
                                        "update_ms_median") if k in r and r[k] is not None)
            print(f"{name} {key}: {brief}", flush=True)
    _save(res, out)
    if a.plot:
        plot(res, Path(a.plot))
    print(json.dumps(res["summary"], indent=1))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

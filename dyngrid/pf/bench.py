"""Benchmarks of the filter pieces, as library functions (used by ``dyngrid bench`` and ``benchmarks/``).

* :func:`bench_filter` — one MCL update (motion sampling, Blake–Zisserman beam model with fused ray casting,
  log-space normalisation, N_eff test and low-variance resampling, weighted mean/covariance) at N particles ×
  B beams over a sequence of real scans, and, in the same run on the same map, scans and odometry, one update
  of the Nav2 AMCL core (PyPI ``amcl``: Nav2's ``pf``, ``DifferentialMotionModel`` and ``BeamModel``, with
  min = max particles so that KLD sampling keeps N, ``max_beams`` = B).  Medians of wall-clock time.
* :func:`bench_resample` — systematic resampling time against N (log–log slope ≈ 1: O(N)).
* :func:`bench_raycast` — rays per second of :class:`~dyngrid.grid.raycast.RayCaster` on a map.

Data: the Intel lab (``intel-corrected.log.gz`` for the map, built with :mod:`dyngrid.mapping` at 0.05 m,
and ``intel.clf.bz2`` for the scans) when the shared data folder is found; otherwise :func:`office_map`,
a procedural floor plan, with scans simulated on it.
"""

from __future__ import annotations

import os
import platform
import time
from pathlib import Path

import numpy as np

from dyngrid.errors import OptionError

INTEL = ("intel-lab/intel-corrected.log.gz", "intel-lab/intel.clf.bz2")


def find_data_dir(start: str | Path | None = None) -> Path | None:
    """The shared data folder: ``$DYNGRID_DATA``, or ``../shared/data`` / ``/work/shared/data``."""
    cands = []
    if os.environ.get("DYNGRID_DATA"):
        cands.append(Path(os.environ["DYNGRID_DATA"]))
    here = Path(start) if start is not None else Path(__file__).resolve().parents[2]
    cands += [here / ".." / "shared" / "data", Path("/work/shared/data")]
    for c in cands:
        if (c / INTEL[0]).exists() and (c / INTEL[1]).exists():
            return c.resolve()
    return None


def office_map(seed: int = 3, size_m: float = 30.0, resolution: float = 0.05):
    """Procedural floor plan: outer wall, 3 × 3 rooms with doorways along 1.5 m corridors, boxes inside."""
    from dyngrid.grid.gridmap import GridMap

    rng = np.random.default_rng(seed)
    n = int(round(size_m / resolution))
    occ = np.zeros((n, n), dtype=bool)

    def box(x0, y0, x1, y1, val=True):
        occ[max(int(y0 / resolution), 0):min(int(np.ceil(y1 / resolution)), n),
            max(int(x0 / resolution), 0):min(int(np.ceil(x1 / resolution)), n)] = val

    w = 0.15
    box(0, 0, size_m, w), box(0, size_m - w, size_m, size_m), box(0, 0, w, size_m), box(size_m - w, 0, size_m, size_m)
    cor = 1.5
    room = (size_m - 2 * w - 4 * cor) / 3
    for a in range(3):
        for b in range(3):
            x0, y0 = w + cor + a * (room + cor), w + cor + b * (room + cor)
            x1, y1 = x0 + room, y0 + room
            box(x0, y0, x1, y0 + w), box(x0, y1 - w, x1, y1), box(x0, y0, x0 + w, y1), box(x1 - w, y0, x1, y1)
            u = rng.uniform(1.0, room - 2.0, 4)
            box(x0 + u[0], y0 - 0.01, x0 + u[0] + 0.9, y0 + w + 0.01, False)
            box(x0 + u[1], y1 - w - 0.01, x0 + u[1] + 0.9, y1 + 0.01, False)
            box(x0 - 0.01, y0 + u[2], x0 + w + 0.01, y0 + u[2] + 0.9, False)
            box(x1 - w - 0.01, y0 + u[3], x1 + 0.01, y0 + u[3] + 0.9, False)
            for _ in range(rng.integers(3, 7)):
                bw, bh = rng.uniform(0.3, 1.2, 2)
                cx, cy = rng.uniform(x0 + 0.6, x1 - 0.6 - bw), rng.uniform(y0 + 0.6, y1 - 0.6 - bh)
                box(cx, cy, cx + bw, cy + bh)
    return GridMap(occ.astype(np.float32), resolution, (0.0, 0.0, 0.0), source="office_map")


def load_scenario(data_dir: Path | None = None, scans: int = 30, seed: int = 0):
    """``(gridmap, log_subset, reference_poses, description)`` for the filter benchmark.

    Intel: map from the corrected log; ``scans`` consecutive raw scans starting at the 20th corrected scan
    (the robot moving), reference = corrected poses there.  Otherwise: the office map and scans simulated
    along a corridor from a known start (180 beams, 12 m max range, σ = 3 cm).
    """
    if data_dir is not None:
        from dyngrid.io.carmen import read_scanlog
        from dyngrid.mapping.occupancy import MappingOptions, build_occupancy_map
        from dyngrid.io.reference import load_reference

        corrected = read_scanlog(data_dir / INTEL[0])
        gm = build_occupancy_map(corrected, "pose", MappingOptions(resolution=0.05))
        raw = read_scanlog(data_dir / INTEL[1])
        ref = load_reference(data_dir / INTEL[0], raw)
        have = np.flatnonzero(np.isfinite(ref).all(axis=1))
        i0 = int(have[20])
        sub = raw.subset(slice(i0, i0 + scans))
        return gm, sub, ref[i0:i0 + scans], (f"Intel lab: map {gm.width}x{gm.height} cells at 0.05 m from "
                                              f"intel-corrected.log.gz; raw intel.clf.bz2 scans {i0}..{i0 + scans - 1}")
    from dyngrid.geometry import ominus, oplus
    from dyngrid.grid.raycast import RayCaster
    from dyngrid.io.scanlog import LaserConfig, ScanLog

    gm = office_map()
    rng = np.random.default_rng(seed)
    caster = RayCaster(gm, threshold=0.5, max_range=12.0)
    y = 0.15 + 0.75
    truth = np.column_stack([np.linspace(2.0, 2.0 + 0.1 * (scans - 1), scans), np.full(scans, y + 8.0),
                             np.zeros(scans)])
    truth[:, 1] = 0.15 + 1.5 + (30 - 0.3 - 6) / 3 + 0.75   # in the first horizontal corridor
    angles = np.linspace(-np.pi / 2, np.pi / 2, 180)
    r = caster.cast(truth, angles)
    r = np.where(r < 12.0, r + rng.normal(0, 0.03, r.shape), 12.0)
    odom = np.array([oplus(np.zeros(3), ominus(truth[0], t)) for t in truth])
    laser = LaserConfig(180, -np.pi / 2, np.pi / 179, 12.0)
    t = np.arange(scans) * 0.2
    log = ScanLog(timestamps=t, ranges=np.clip(r, 0, 12.0), odom=odom, pose=odom.copy(), laser=laser,
                  logger_timestamps=t, true_pose=truth, source="office_map simulation")
    return gm, log, truth, "procedural office map 600x600 cells at 0.05 m; 180-beam scans simulated"


def _amcl_grid(gridmap):
    import amcl

    occ = gridmap.occupied_mask()
    free = gridmap.free_mask()
    data = np.full(gridmap.shape, -1, dtype=np.int64)
    data[free] = 0
    data[occ] = 100
    return amcl.create_occupancy_grid_from_list(data.tolist(), gridmap.resolution, gridmap.origin[0],
                                                gridmap.origin[1])


def bench_amcl(gridmap, log, init_pose, particles: int, beams: int, init_cov=(0.25, 0.25, 0.1),
               alphas=(0.2, 0.05, 0.02, 0.05), sigma_hit: float = 0.2) -> dict:
    """Time ``amcl.AMCL.update`` (Nav2 AMCL core) per scan of ``log``; raises ImportError without ``amcl``."""
    import amcl

    loc = amcl.AMCL(particles, particles, 0.0, 0.0, amcl.MotionParameters(*alphas, 0.0),
                    amcl.LaserParameters(0.95, 0.1, 0.05, 0.05, sigma_hit, 0.1, 0.05, int(beams)), "differential")
    loc.set_map(_amcl_grid(gridmap))
    loc.set_initial_pose(amcl.Vector3D(*map(float, init_pose)), amcl.create_diagonal_covariance(*init_cov))
    loc.set_laser_pose(amcl.Vector3D(*map(float, log.laser.offset)))
    a = log.laser.angles
    ms, cpu, est = [], [], []
    for i in range(len(log)):
        scan = amcl.create_laser_scan_from_list(np.column_stack([log.ranges[i], a]).tolist(), log.laser.max_range)
        od = amcl.Vector3D(*map(float, log.odom[i]))
        t0, c0 = time.perf_counter(), time.process_time()
        loc.update(scan, od)
        ms.append((time.perf_counter() - t0) * 1e3)
        cpu.append((time.process_time() - c0) * 1e3)
        p = loc.get_pose_mean()
        est.append((p.x, p.y, p.theta))
    return {"update_ms": ms, "update_cpu_ms": cpu, "estimates": np.array(est)}


def bench_filter(particles: int = 10000, beams: int = 180, scans: int = 12, seed: int = 0,
                 with_amcl: bool = True, data_dir: Path | None | str = "auto", threads: int | None = None) -> dict:
    """One MCL update at ``particles`` × ``beams`` vs the Nav2 AMCL core, same map, scans and odometry.

    Both filters start from the same Gaussian (σ = 0.5 m, 0.5 m, 0.32 rad around the reference pose),
    use the same motion noise and σ_hit, all ``beams`` beams (max-range readings included: AMCL's beam model
    scores them with its z_max term, ours compares them with the expected range), and count unknown cells as
    obstacles for ray casting (AMCL does).  dyngrid updates at every scan here (no ``update_min_d`` gate),
    as ``amcl.AMCL.update`` does.  The first update of each is discarded (numba compile / cache load).
    """
    from dyngrid.config import set_threads
    from dyngrid.grid.raycast import RayCaster
    from dyngrid.motion.odometry import OdometryMotionConfig
    from dyngrid.pf.mcl import MCL, MCLConfig
    from dyngrid.sensors.beam import BeamModel, BeamModelConfig, subsample_beams

    if particles < 1 or beams < 1 or scans < 3:
        raise OptionError("need particles >= 1, beams >= 1 and scans >= 3")
    nthreads = set_threads(threads)
    if data_dir == "auto":
        data_dir = find_data_dir()
    elif data_dir is not None:
        data_dir = Path(data_dir)
    gm, log, ref, desc = load_scenario(data_dir, scans=scans + 1, seed=seed)
    init = ref[0]
    idx = subsample_beams(log.num_beams, beams)
    alphas = (0.2, 0.05, 0.02, 0.05)
    init_cov = (0.25, 0.25, 0.1)
    caster = RayCaster(gm, threshold=0.6, max_range=log.laser.max_range, unknown_occupied=True)
    sensor = BeamModel(BeamModelConfig(robust="bz", sigma_hit=0.2, d_c=1.0, max_range_policy="compare"), caster)
    mcl = MCL(gm, sensor, log.laser.angles[idx], log.laser.offset, OdometryMotionConfig(*alphas),
              MCLConfig(particles=particles, update_min_d=0.0, update_min_a=0.0, init_cov=init_cov),
              np.random.default_rng(seed))
    mcl.init_gaussian(init)
    ms, cpu, est = [], [], []
    ranges = np.ascontiguousarray(log.ranges[:, idx])
    for i in range(len(log)):
        t0, c0 = time.perf_counter(), time.process_time()
        mcl.update(log.odom[i], ranges[i])
        ms.append((time.perf_counter() - t0) * 1e3)
        cpu.append((time.process_time() - c0) * 1e3)
        est.append(mcl.mean.copy())
    # the update split into its parts, on the last state (weights are overwritten, so a copy)
    parts = _time_parts(mcl, log, ranges)
    out = {
        "benchmark": "filter", "scenario": desc, "particles": int(particles), "beams": int(idx.size),
        "scans_timed": len(log) - 1, "threads": nthreads, "machine": _machine(),
        "dyngrid": {"update_ms_median": float(np.median(ms[1:])), "update_ms_all": ms[1:],
                    "update_cpu_ms_median": float(np.median(cpu[1:])),
                    "parts_ms": parts, "final_error_m": _err(est[-1], ref[-1])},
        "settings": {"alphas": alphas, "init_cov": init_cov, "sigma_hit": 0.2, "d_c": 1.0,
                     "unknown_occupied": True, "max_range_m": log.laser.max_range,
                     "max_range_readings": "included"},
    }
    if with_amcl:
        try:
            r = bench_amcl(gm, log, init, particles, idx.size, init_cov, alphas)
            out["amcl"] = {"update_ms_median": float(np.median(r["update_ms"][1:])),
                           "update_ms_all": r["update_ms"][1:],
                           "update_cpu_ms_median": float(np.median(r["update_cpu_ms"][1:])), "final_error_m": _err(r["estimates"][-1], ref[-1]),
                           "package": _amcl_version()}
            out["speedup_median"] = out["amcl"]["update_ms_median"] / out["dyngrid"]["update_ms_median"]
            out["speedup_cpu_median"] = (out["amcl"]["update_cpu_ms_median"]
                                         / out["dyngrid"]["update_cpu_ms_median"])
        except ImportError as err:
            out["amcl"] = {"error": f"amcl not installed ({err}); pip install amcl"}
    out["loadavg"] = os.getloadavg()
    set_threads(None)
    return out


def _time_parts(mcl, log, ranges, repeats: int = 3) -> dict:
    """Median time [ms] of each step of an update on copies of the current particle set."""
    i = len(log) - 1
    keep_p, keep_w = mcl.particles.copy(), mcl.weights.copy()
    res = {"predict": [], "weight": [], "resample": [], "estimate": []}
    for _ in range(repeats):
        mcl.particles[:], mcl.weights[:] = keep_p, keep_w
        t0 = time.perf_counter()
        mcl.predict(log.odom[i - 1], log.odom[i])
        t1 = time.perf_counter()
        mcl.weight(ranges[i])
        t2 = time.perf_counter()
        from dyngrid.pf.resample import systematic_resample

        idx = systematic_resample(mcl.weights, mcl.rng)
        mcl.particles[:] = mcl.particles[idx]
        t3 = time.perf_counter()
        mcl._estimate()
        t4 = time.perf_counter()
        for k, (a, b) in zip(res, ((t0, t1), (t1, t2), (t2, t3), (t3, t4))):
            res[k].append((b - a) * 1e3)
    mcl.particles[:], mcl.weights[:] = keep_p, keep_w
    return {k: float(np.median(v)) for k, v in res.items()}


def bench_resample(sizes=(1000, 3000, 10000, 30000, 100000, 300000, 1000000), repeats: int = 7,
                   seed: int = 0) -> dict:
    """Median time [ms] of :func:`~dyngrid.pf.resample.systematic_resample` per N and the log–log slope."""
    from dyngrid.pf.resample import _pointer_pass, systematic_resample

    rng = np.random.default_rng(seed)
    systematic_resample(np.ones(10), u0=0.5)  # compile / load cache
    rows = []
    for n in sizes:
        w = rng.random(n) ** 4
        w /= w.sum()
        out = np.empty(n, dtype=np.int64)
        u = np.array([0.5])
        ts, tk = [], []
        for _ in range(repeats):
            t0 = time.perf_counter()
            systematic_resample(w, rng)
            t1 = time.perf_counter()
            u[0] = rng.random()
            c1 = time.process_time()
            _pointer_pass(w, u, True, out)  # the kernel alone, output preallocated; CPU time: this
            c2 = time.process_time()        # machine is shared, wall time of long calls includes waits
            ts.append((t1 - t0) * 1e3)
            tk.append((c2 - c1) * 1e3)
        rows.append({"n": int(n), "ms_median": float(np.median(ts)), "kernel_cpu_ms_median": float(np.median(tk)),
                     "ns_per_particle": float(np.median(ts)) * 1e6 / n,
                     "kernel_cpu_ns_per_particle": float(np.median(tk)) * 1e6 / n})
    ln = np.log([r["n"] for r in rows])
    lt = np.log([max(r["kernel_cpu_ms_median"], 1e-6) for r in rows])
    big = ln >= np.log(10000)  # small N: call overhead and the CPU clock's resolution
    slope = float(np.polyfit(ln[big], lt[big], 1)[0]) if big.sum() >= 2 else float("nan")
    lf = np.log([r["ms_median"] for r in rows])
    slope_front = float(np.polyfit(ln[big], lf[big], 1)[0]) if big.sum() >= 2 else float("nan")
    return {"benchmark": "resample", "method": "systematic (PR Table 4.4)", "rows": rows,
            "loglog_slope_kernel_cpu_n_ge_10000": slope, "loglog_slope_wall_n_ge_10000": slope_front, "machine": _machine(), "loadavg": os.getloadavg()}


def bench_raycast(gridmap=None, particles: int = 2000, beams: int = 180, max_range: float = 12.0,
                  repeats: int = 5, seed: int = 1, threads: int | None = None) -> dict:
    """Rays per second of ``RayCaster.cast`` (exact method) from poses uniform over free cells."""
    from dyngrid.config import set_threads
    from dyngrid.grid.raycast import RayCaster

    nthreads = set_threads(threads)
    gm = gridmap if gridmap is not None else office_map()
    rng = np.random.default_rng(seed)
    iy, ix = np.nonzero(gm.free_mask())
    k = rng.integers(0, iy.size, particles)
    xy = gm.cell_to_world(ix[k], iy[k])
    poses = np.column_stack([xy, rng.uniform(-np.pi, np.pi, particles)])
    angles = np.linspace(-np.pi / 2, np.pi / 2, beams)
    rc = RayCaster(gm, threshold=0.5, max_range=max_range)
    out = rc.cast(poses, angles)
    ts = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        rc.cast(poses, angles, out=out)
        ts.append(time.perf_counter() - t0)
    med = float(np.median(ts))
    set_threads(None)
    return {"benchmark": "raycast", "map": gm.source or "given map", "shape": list(gm.shape),
            "resolution_m": gm.resolution, "particles": particles, "beams": beams, "max_range_m": max_range,
            "threads": nthreads, "rays_per_s": particles * beams / med, "median_s": med,
            "mean_range_m": float(out.mean()), "machine": _machine(), "loadavg": os.getloadavg()}


def _err(a, b) -> float:
    return float(np.hypot(a[0] - b[0], a[1] - b[1]))


def _amcl_version() -> str:
    try:
        from importlib.metadata import version

        return f"amcl {version('amcl')}"
    except Exception:  # pragma: no cover - metadata missing
        return "amcl"


def _machine() -> dict:
    return {"cpus": os.cpu_count(), "platform": platform.platform(), "python": platform.python_version()}

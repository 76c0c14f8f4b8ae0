"""RBPF-HMM vs MCL update cost and local-map memory, side by side in one run.

Setting: the simulated parking lot (``dyngrid simulate parking-lot``, 0.1 m grid), the prior map the
experiments give MCL-S and RBPF-HMM (every session of the day joined into one run and mapped from its poses,
as ``dyngrid experiment`` prepares ``cache/mcl_s.yaml``; built in a temporary directory unless ``--map``), a
dynamic grid (``--dynamic DYN.npz`` learned with
``dyngrid learn``; without it, every parking-spot cell gets entry/exit rates of 1/(3 h), which exercises
the same code), and real scans of one session.  Both filters get the same particles, scans and odometry;
each timed update is the full ``update()`` (motion, weighting, resampling, and for RBPF-HMM the map update).

``--schedule`` chooses the scans.  ``spaced`` (the default, which the option sets' JSON files were measured
with) takes ``--updates + 2`` scans evenly spread over the session, so between two updates the robot travels
tens of metres and the 500 tracking particles spread over metres: a stress test of the weight, which traces
further from poses off the robot's.  ``protocol`` updates as a run of ``dyngrid experiment`` does: from a
start drawn among the scans with a ground-truth pose (``--seed``), whenever the odometry moved 0.1 m or
turned 0.1 rad (the protocol's ``update_min_d`` / ``update_min_a``); in the tracking setting from a Gaussian
around the true pose (as the protocol's tracking runs) and timed after 10 updates, in the global one from a
uniform start and timed from the third update (the first updates of a global run, while the particles are
spread); ``benchmarks/bench_rbpf_day.py`` runs it on every session of the day.  Each setting's ``schedule``
in the JSON names it.

Writes JSON (``--out``, default ``benchmarks/results/bench_rbpf.json``; ``map.prior`` is ``"mcl-s"`` or the
``--map`` given) and prints medians.

    python benchmarks/bench_rbpf.py [--data DAY_DIR] [--updates 15] [--weight bz|marginal|exact|objects|joint] [--static-source map|learned|place]
                                    [--dynamic-rule flip|changed] [--max-range-policy compare|skip|floor]
                                    [--weight-beams N] [--weight-beam-pick even|top-up]
                                    [--schedule spaced|protocol] [--seed S]

``--weight``/``--dynamic-rule`` time the RBPF-HMM option sets of the ablation (``experiments/ablation.py``:
its objects row uses ``--weight objects --static-source learned``, its paper row ``--weight bz --dynamic-rule
flip``); the defaults are RBPF-HMM's (the marginal weight, the changed cells).
``--max-range-policy`` is RBPF-HMM's no-return policy and MCL's (``skip``: MCL then casts no ray for those
beams; ``compare``; ``floor``, RBPF-HMM's alone: MCL compares); by default RBPF-HMM's in each mode
(:data:`dyngrid.config.RBPF_MAX_RANGE_DEFAULTS`): floored in the tracking setting (500 particles), compared in
the global one (10,000).  The JSON's ``rbpf.max_range_policy`` is the option (null: by mode), each setting's
``max_range_policy`` RBPF-HMM's policy in it and ``mcl_max_range_policy`` MCL's.  ``--weight-beams`` is
RBPF-HMM's beams in the weight, by default those of each mode (:data:`dyngrid.config.RBPF_WEIGHT_BEAMS_DEFAULTS`:
60 at 500 particles, 90 at 10,000; MCL weighs every beam); the JSON's ``rbpf.weight_beams`` is the option (null:
by mode), each setting's ``weight_beams`` the beams it weighed; ``--weight-beam-pick`` how it picks them (by default
by mode, :data:`dyngrid.config.RBPF_WEIGHT_BEAM_PICK_DEFAULTS`), each setting's ``weight_beam_pick`` the pick and
``weighed_beams_mean`` the mean beams per weight (topped up with returned readings: more than ``weight_beams``).

``--breakdown`` (the marginal and objects weights) times, after the 10,000-particle updates, on one thread and
on those particles and the last scan: the weight kernel; its candidate pass alone (every beam traced through
static obstacles and every dynamic cell to its cut, :func:`dyngrid.rbpf.kernels.cast_fan_stops`); the same
pass with the static obstacles alone as stop cells — the lower bound of any scheme that skips the dynamic
cells a beam crosses — and MCL's whole sensor model on the same poses.  Medians of 5 (``"breakdown"`` in the
JSON).
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import os
import platform
import resource
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from dyngrid.config import (MAX_RANGE_POLICIES, RBPF_MAX_RANGE_DEFAULTS, RBPF_MAX_RANGE_POLICIES, RBPF_STATIC_SOURCES,
                            RBPF_WEIGHT_BEAM_PICK_DEFAULTS, RBPF_WEIGHT_BEAM_PICKS, RBPF_WEIGHT_BEAMS_DEFAULTS,
                            RBPF_WEIGHTS)


def _day(data: str | None) -> Path:
    if data:
        return Path(data)
    d = Path(tempfile.mkdtemp(prefix="bench_rbpf_"))
    subprocess.run([sys.executable, "-m", "dyngrid", "simulate", "parking-lot", "--out", str(d), "--seed", "1",
                    "--quiet"], check=True)
    return d


def _spot_rates(manifest: dict, gridmap, rate: float):
    from matplotlib.path import Path as MPath

    H, W = gridmap.shape
    xy = gridmap.cell_to_world(*np.meshgrid(np.arange(W), np.arange(H)))
    pts = xy.reshape(-1, 2)
    inside = np.zeros(H * W, bool)
    for poly in manifest["spots"]["polygons"]:
        inside |= MPath(np.asarray(poly)).contains_points(pts)
    qe = np.where(inside, rate, 0.0).reshape(H, W)
    return qe, qe.copy()


def _pass_kernel():
    """A numba function that runs the candidate pass of the marginal weights over all particles (built on
    first use, so ``--help`` does not compile)."""
    from numba import njit

    from dyngrid.rbpf import kernels as K

    @njit(cache=False)
    def candidate_pass(grid, bel, maps, scan, par):
        cut_t = K._cut_cells(grid, par, scan.ranges_m)
        stops = K._stop_records(scan.cos_a.size)
        belief = bel.shared.copy()
        n = 0
        for i in range(scan.poses.shape[0]):
            on_map, gx, gy, ct, st = K._cast_particle(grid, bel, maps, scan, i, cut_t, stops, belief)
            if on_map:
                n += stops.n.sum()
                K._unscatter_beliefs(maps, bel, i, belief)
        return n

    return candidate_pass


def _breakdown(rb, sensor, ranges) -> dict:
    """Single-thread times [ms] of the weight, its candidate pass, the pass on static stop cells only, and MCL's
    sensor model, on ``rb``'s particles and the scan ``ranges`` (medians of 5)."""
    import numba

    from dyngrid.rbpf import kernels as K

    candidate_pass = _pass_kernel()
    lp = rb.laser_poses()
    r, cos_a, sin_a = rb._weighed_beams(ranges)
    scan = rb._scan(lp, r, cos_a, sin_a)
    full = rb._candidate_grid()
    sh = rb.shared
    code = np.empty_like(rb._code_marginal())
    K.free_radius_code(sh.static_occ.copy(), rb._g, rb._d2, code)
    static_only = rb._make_grid(code)
    out = np.empty(lp.shape[0])

    def median_ms(f):
        f()
        t = []
        for _ in range(5):
            tic = time.perf_counter()
            f()
            t.append((time.perf_counter() - tic) * 1e3)
        return float(np.median(t))

    threads = numba.get_num_threads()
    numba.set_num_threads(1)
    try:
        res = {"particles": int(lp.shape[0]), "beams": int(r.size), "threads": 1,
               "weight_ms": median_ms(lambda: rb.weight_kernel.weigh(full, rb._belief(), rb._maps(), scan,
                                                                     rb.params, out)),
               "candidate_pass_ms": median_ms(lambda: candidate_pass(full, rb._belief(), rb._maps(), scan,
                                                                     rb.params)),
               "static_stops_pass_ms": median_ms(lambda: candidate_pass(static_only, rb._belief(), rb._maps(),
                                                                        scan, rb.params)),
               "mcl_sensor_ms": median_ms(lambda: sensor.log_likelihood(lp, ranges, rb.angles))}
    finally:
        numba.set_num_threads(threads)
    return res


def _schedule(log, schedule: str, mode: str, updates: int, seed: int) -> tuple[np.ndarray, int, int]:
    """``(scans, timed_from, start)``: the scan indexes both filters update on, the first of them timed, and
    the scan whose true pose the tracking start is drawn around (``--schedule``, see above; the protocol's
    start drawn with ``seed``)."""
    if schedule == "spaced":
        step = max(1, len(log) // (updates + 3))
        return np.arange(updates + 2) * step, 2, 0
    from dyngrid.experiments.protocol import default_spec
    from dyngrid.experiments.runs import update_schedule

    spec = default_spec("tracking")  # the protocol's update thresholds, the same in every experiment
    have = np.flatnonzero(np.all(np.isfinite(log.true_pose), axis=1))
    timed_from = 10 if mode == "tracking" else 2
    rng = np.random.default_rng(seed)
    for _ in range(1000 if have.size else 0):  # a start drawn as the protocol draws one: where the run fits
        start = int(have[rng.integers(0, have.size)])
        scans = update_schedule(log.odom, start, len(log), spec.update_min_d, spec.update_min_a,
                                limit=timed_from + updates)
        if scans.size == timed_from + updates:
            return scans, timed_from, start
    raise SystemExit(f"{log.source}: no start with {timed_from + updates} updates and a ground-truth pose")


def _mcl_s_map(day: Path) -> Path:
    """The map ``dyngrid experiment`` gives MCL-S and RBPF-HMM on ``day``: every session joined into one run
    and mapped from its poses (:func:`dyngrid.experiments.prepare.prepare_day`), in a temporary directory."""
    from dyngrid.experiments.prepare import prepare_day

    return Path(prepare_day(day, tempfile.mkdtemp(prefix="bench_rbpf_map_"), need=("mcl_s",)).mcl_s_map)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--data", help="day directory of 'dyngrid simulate parking-lot' (default: simulate one)")
    ap.add_argument("--map", help="prior map YAML (default: the day's sessions joined and mapped, the experiments' "
                                  "MCL-S map)")
    ap.add_argument("--dynamic", help="learned dynamic grid .npz (default: synthetic spot rates)")
    ap.add_argument("--session", type=int, default=5, help="session index whose scans are used")
    ap.add_argument("--updates", type=int, default=15, help="timed updates per setting")
    ap.add_argument("--weight", choices=RBPF_WEIGHTS, default="marginal",
                    help="RBPF-HMM scan likelihood (default marginal, RBPF-HMM's)")
    ap.add_argument("--static-source", choices=RBPF_STATIC_SOURCES, default="map",
                    help="RBPF-HMM's static obstacles: the map's, the dynamic grid's where it has observations, "
                         "or the empty place's (the day's static_map)")
    ap.add_argument("--dynamic-rule", choices=("flip", "changed"), default="changed",
                    help="which cells are dynamic (default changed, RBPF-HMM's)")
    ap.add_argument("--max-range-policy", choices=RBPF_MAX_RANGE_POLICIES, default=None,
                    help="RBPF-HMM's no-return readings, and MCL's (compared where RBPF-HMM floors them): "
                         "left out, compared or floored (default: RBPF-HMM's in each mode, floored at 500 "
                         "particles (tracking) and compared at 10,000 (global))")
    ap.add_argument("--weight-beams", type=int, default=None,
                    help="at most this many beams in RBPF-HMM's scan likelihood (default: by mode, 60 at 500 "
                         "particles (tracking), 90 at 10,000 (global); 0: all)")
    ap.add_argument("--weight-beam-pick", choices=RBPF_WEIGHT_BEAM_PICKS, default=None,
                    help="RBPF-HMM's weight beams evenly spread or topped up with returned readings (default: by "
                         "mode, top-up at 500 particles (tracking), even at 10,000 (global))")
    ap.add_argument("--schedule", choices=("spaced", "protocol"), default="spaced",
                    help="the scans updated: spread evenly over the session (default), or as a run of the protocol "
                         "updates (see above)")
    ap.add_argument("--seed", type=int, default=7, help="the protocol schedule's start draw (default 7)")
    ap.add_argument("--breakdown", action="store_true",
                    help="also time the marginal weight's parts on one thread at 10,000 particles (see above)")
    ap.add_argument("--out", default="benchmarks/results/bench_rbpf.json")
    a = ap.parse_args(argv)

    from dyngrid.config import set_threads
    from dyngrid.grid.raycast import RayCaster
    from dyngrid.io.carmen import read_scanlog
    from dyngrid.io.mapserver import load_map
    from dyngrid.io.outputs import write_json
    from dyngrid.pf.mcl import MCL, MCLConfig
    from dyngrid.rbpf.filter import RBPFConfig, RBPFHMM, SharedBelief
    from dyngrid.sensors.beam import BeamModel, BeamModelConfig

    threads = set_threads()
    day = _day(a.data)
    man = json.loads((day / "manifest.json").read_text())
    sess = man["sessions"][a.session]
    prior = load_map(a.map or _mcl_s_map(day))
    log = read_scanlog(day / sess["log"])
    if a.dynamic:
        from dyngrid.hmm.dynamic_grid import load_dynamic

        dg = load_dynamic(a.dynamic)
        qe, qx = dg.entry_rate, dg.exit_rate
        dyn_src = a.dynamic
    else:
        qe, qx = _spot_rates(man, prior, 1.0 / 10800.0)
        dyn_src = "synthetic: parking-spot cells, entry = exit = 1/(3 h)"
    angles = log.laser.angles
    maxr = log.laser.max_range
    results = {"machine": {"cpus": os.cpu_count(), "numba_threads": threads, "platform": platform.platform(),
                           "python": platform.python_version()},
               "map": {"prior": a.map or "mcl-s", "shape": list(prior.shape), "resolution": prior.resolution},
               "dynamic": dyn_src, "beams": int(angles.size), "settings": []}

    rbcfg = RBPFConfig(weight=a.weight, dynamic_rule=a.dynamic_rule, static_source=a.static_source,
                       **({} if a.weight_beams is None else {"weight_beams": a.weight_beams}))
    results["rbpf"] = {"weight": a.weight, "dynamic_rule": a.dynamic_rule, "static_source": a.static_source,
                       "max_range_policy": a.max_range_policy, "weight_beams": a.weight_beams,
                       "weight_beam_pick": a.weight_beam_pick}
    if a.static_source != "map" and not a.dynamic:
        ap.error(f"--static-source {a.static_source} needs --dynamic DYN.npz")
    place = load_map(day / man["static_map"]) if a.static_source == "place" else None  # the empty place
    if a.dynamic:  # as the experiments build it: the grid's stationary occupancy and dynamic cells
        shared = SharedBelief(prior, qe, qx, dg.stationary, config=rbcfg, dynamic=rbcfg.dynamic_cells(dg, place),
                              static_prob=rbcfg.static_prob(dg, place))
    else:
        shared = SharedBelief(prior, qe, qx, config=rbcfg)
    results["dynamic_cells"] = shared.num_dynamic
    caster = RayCaster(prior, threshold=0.6, max_range=maxr)
    for mode, n in (("tracking", 500), ("global", 10_000)):
        scans, timed_from, start = _schedule(log, a.schedule, mode, a.updates, a.seed)
        policy = a.max_range_policy or RBPF_MAX_RANGE_DEFAULTS[mode]
        wb = RBPF_WEIGHT_BEAMS_DEFAULTS[mode] if a.weight_beams is None else a.weight_beams
        pick = a.weight_beam_pick or RBPF_WEIGHT_BEAM_PICK_DEFAULTS[mode]
        mcl_policy = policy if policy in MAX_RANGE_POLICIES else "compare"
        sensor = BeamModel(BeamModelConfig(max_range_policy=mcl_policy), caster)
        cfg = MCLConfig(particles=n, update_min_d=0.0, update_min_a=0.0)
        mcl = MCL(prior, sensor, angles, log.laser.offset, config=cfg, rng=np.random.default_rng(7))
        rb = RBPFHMM(shared, angles, maxr, log.laser.offset, config=cfg,
                     rbpf=dataclasses.replace(rbcfg, max_range_policy=policy, weight_beams=wb,
                                              weight_beam_pick=pick),
                     rng=np.random.default_rng(7))
        for f in (mcl, rb):
            if mode == "tracking":
                f.init_gaussian(log.true_pose[start], np.diag([1.0, 1.0, 0.5]))
            else:
                f.init_uniform()
        t_m, t_r, c_m, c_r = [], [], [], []
        for k, i in enumerate(scans):
            for f, acc, cacc in ((mcl, t_m, c_m), (rb, t_r, c_r)):
                tic = time.perf_counter()
                cic = time.process_time()
                if f is rb:
                    f.update(log.odom[i], log.ranges[i], t=float(log.timestamps[i]))
                else:
                    f.update(log.odom[i], log.ranges[i])
                if k >= timed_from:  # not the first: compilation / cache loading (tracking: convergence too)
                    acc.append((time.perf_counter() - tic) * 1e3)
                    cacc.append((time.process_time() - cic) * 1e3)
        st = rb.local_map_stats()
        row = {"mode": mode, "particles": n, "schedule": a.schedule, "scans": [int(scans[0]), int(scans[-1])],
               "timed_updates": len(t_r), "max_range_policy": policy, "mcl_max_range_policy": mcl_policy,
               "weight_beams": wb, "weight_beam_pick": pick,
               "weighed_beams_mean": rb.weighed_beams / max(rb.weighs, 1),
               "mcl_update_ms_median": float(np.median(t_m)),
               "rbpf_update_ms_median": float(np.median(t_r)),
               "ratio_rbpf_over_mcl": float(np.median(t_r) / np.median(t_m)),
               "mcl_update_cpu_ms_median": float(np.median(c_m)), "rbpf_update_cpu_ms_median": float(np.median(c_r)),
               "ratio_cpu": float(np.median(c_r) / np.median(c_m)), **st,
               "full_grid_rbpf_bytes": int(n * prior.shape[0] * prior.shape[1] * 8)}
        results["settings"].append(row)
        print(f"{mode:8s} N={n:6d}: MCL {row['mcl_update_ms_median']:7.1f} ms  RBPF-HMM "
              f"{row['rbpf_update_ms_median']:7.1f} ms  (x{row['ratio_rbpf_over_mcl']:.2f}; CPU "
              f"{row['mcl_update_cpu_ms_median']:.0f} vs {row['rbpf_update_cpu_ms_median']:.0f} ms, "
              f"x{row['ratio_cpu']:.2f})  local maps "
              f"{st['local_map_bytes_max'] / 1e6:.1f} MB allocated, {st['local_map_live_bytes_max'] / 1e6:.2f} MB "
              f"live, {st['local_map_cells_mean']:.0f} cells mean / {st['local_map_cells_max']} max per particle")
        if a.breakdown and mode == "global":
            if not rb.weight_kernel.candidates:
                ap.error("--breakdown needs a weight with a candidate pass (marginal, objects or joint)")
            results["breakdown"] = bd = _breakdown(rb, sensor, log.ranges[scans[-1]])
            print(f"breakdown, one thread, N={bd['particles']}: weight {bd['weight_ms']:.1f} ms, candidate pass "
                  f"{bd['candidate_pass_ms']:.1f} ms, the pass on static stop cells only "
                  f"{bd['static_stops_pass_ms']:.1f} ms; MCL's sensor model {bd['mcl_sensor_ms']:.1f} ms")
    results["load_average"] = os.getloadavg()
    results["peak_rss_mb"] = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0
    out = Path(a.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    write_json(out, results, indent=2)  # atomically: bench_rbpf_day.py resumes from these files
    print(f"peak RSS {results['peak_rss_mb']:.0f} MB; wrote {out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())

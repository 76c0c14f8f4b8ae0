"""Probe: does RBPF-HMM fail less in the 7 am / 8 am sessions when its dynamic cells start from the dynamic
grid's *smoothed* belief at the session start instead of the stationary occupancy π?

The smoothed belief (:func:`dyngrid.hmm.learn.smoothed_belief_at`) is each cell's posterior at the session's
first scan given the records of the other 11 sessions, before and after it, with the leave-one-out grid's
rates — the same information experience maps hold.  ``--rule changed`` also makes every cell that changed in
the data dynamic (:func:`dyngrid.hmm.dynamic_grid.dynamic_cells`), so a car that came and stayed is not a
static obstacle.  The tracking runs (seeds, starts, 500 particles, 100 updates) are the experiment's own; the
probe patches RBPF-HMM in this process, prints one line per run and writes nothing into the results
directory (it plans in a scratch directory linked to RESULTS/cache).

Usage::

    python experiments/probes/morning_prior.py --data DAY --results experiments/results --session s02_0800
        [--runs 15] [--rule flip|changed] [--prior smoothed|stationary]

Results on the simulated day (seed 0), 15 runs each, failures at 7 am / 8 am (noon where given); the protocol
default (``--prior stationary``, flip rule, MCL-S static cells, BZ weight) gives 7 / 7 (noon 0):

==========================================================  =========
options                                                     failures
==========================================================  =========
``--prior smoothed``                                        7 / 5
``--prior smoothed --rule changed``                         7 / 7
``--prior stationary --static empty``                       9 / 5
``--prior smoothed --rule changed --static empty``          – / 4
``--prior stationary --map-update concentrated``            – / 5
``--prior free --static empty`` (no car anywhere at first)  – / 1
``--prior free`` (MCL-S static cells)                       – / 6, noon 4
``--prior smoothed --rule changed --weight marginal``       4 / 2, noon 0
same, ``--static empty``                                    – / 1
same, ``--static learned``                                  5 / 2
``--prior free --rule changed --weight marginal``           4 / –
same, ``--static empty``                                    0 / –
``--prior smoothed --rule changed --weight objects``        3 / –
same, ``--static learned``                                  1 / 1, 10 am 0
==========================================================  =========

A car the map shows but the lot does not have (a phantom) costs far more than a car the map lacks; the
marginal weight scores a beam through an uncertain cell by the chance the car is gone, which the smoothed
start makes uncertain where it should be.  ``--static learned`` (static cells from the leave-one-out grid where
it has records, so the test session's own cars and the MCL-S map's artefacts, such as a 1.5 m line of hits on
the north lane, are not static obstacles) changes nothing: the 7 am phantoms are the smoothed start's dynamic
cells (1,305 of the 1,475 it shows occupied are free at 7 am), extrapolated back from 8 am by rates that do not
know the morning rush.

The failing 7 am runs start on the north lane, where the lot is empty then: 160 of 180 beams return nothing,
and with independent cells a no-return beam through a spot the start believes taken with 0.3 scores
0.7ⁿ over the car's n ≈ 20–45 cells — the BZ floor — so the particles turn towards the headings whose beams
cross the fewest spots (the estimate's heading drifted 2.5 rad in 90 scans while the robot drove straight).
``--weight objects`` takes each run of dynamic cells on a beam as one object (there or not: 0.7); it fixes that,
and what is left at 7 am goes with ``--static learned``: 293 cells of the MCL-S map that RBPF-HMM would keep as
static obstacles are free at 7 am (a log-odds map of the whole day, the test session included), and the
leave-one-out grid's own occupancy does not hold them.
"""

from __future__ import annotations

import argparse
import json
import sys
import tempfile
from pathlib import Path

import numpy as np


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--data", required=True)
    ap.add_argument("--results", required=True, help="results directory with the prepared cache")
    ap.add_argument("--session", required=True)
    ap.add_argument("--runs", type=int, default=15)
    ap.add_argument("--rule", choices=("flip", "changed"), default="flip")
    ap.add_argument("--prior", choices=("smoothed", "stationary", "free"), default="smoothed",
                    help="free: every dynamic cell starts at 0.02 (a diagnostic: no dynamic obstacle at first)")
    ap.add_argument("--static", choices=("mcl-s", "empty", "learned"), default="mcl-s",
                    help="the map RBPF-HMM's static cells come from: the MCL-S map (the protocol), the "
                         "empty-lot map, or the leave-one-out grid's stationary occupancy where it has records "
                         "(the MCL-S map elsewhere)")
    ap.add_argument("--map-update", choices=("always", "concentrated"), default="always")
    ap.add_argument("--weight", choices=("bz", "marginal", "exact", "objects"), default="bz")
    a = ap.parse_args(argv)

    import dyngrid.experiments.runs as R
    import dyngrid.rbpf.filter as F
    from dyngrid.experiments.plan import plan_experiment
    from dyngrid.experiments.runs import run_one
    from dyngrid.grid.traversal import GridGeometry
    from dyngrid.hmm.dynamic_grid import DynamicGrid
    from dyngrid.hmm.learn import smoothed_belief_at
    from dyngrid.hmm.observations import collect_observations
    from dyngrid.io.carmen import read_scanlog
    from dyngrid.io.mapserver import load_map

    # plan in a scratch directory that shares the prepared cache, so no config.json of RESULTS is touched
    scratch = Path(tempfile.mkdtemp(prefix="dyngrid-probe-"))
    (scratch / "cache").symlink_to(Path(a.results).resolve() / "cache")
    plan = plan_experiment("tracking", a.data, scratch, {"methods": ["rbpf-hmm"], "sessions": [a.session],
                                                          "runs": a.runs, "rbpf_weight": a.weight,
                                                          "rbpf_static": "learned" if a.static == "learned" else "map"})
    day = plan.day
    names = list(day.session_names)
    if a.prior == "smoothed":
        geom = GridGeometry.of(load_map(day.mcl_s_map))
        logs = [read_scanlog(s.log) for s in day.sessions]
        obs = collect_observations(logs, geom, poses="auto").without([names.index(a.session)])
        dg = DynamicGrid.load(day.dynamic_grid(a.session))
        t0 = float(logs[names.index(a.session)].timestamps[0])
        belief = smoothed_belief_at(obs, dg, t0)
        init = F.SharedBelief.__init__

        def patched(self, *args, **kw):
            init(self, *args, **kw)
            self.p_ref = np.clip(belief[self.cell_index], 0.02, 0.98)
            self.t_ref = t0  # the belief is that of the session's start

        F.SharedBelief.__init__ = patched
    elif a.prior == "free":
        init = F.SharedBelief.__init__

        def patched_free(self, *args, **kw):
            init(self, *args, **kw)
            self.p_ref = np.full_like(self.p_ref, 0.02)

        F.SharedBelief.__init__ = patched_free
    if a.static == "empty":
        map_of = R._map_of
        R._map_of = lambda task, method: task.day.static_map if method == "rbpf-hmm" else map_of(task, method)
    if a.map_update != "always":
        cfg_init = F.RBPFConfig.__init__

        def cfg_patched(self, *args, **kw):
            kw.setdefault("map_update", a.map_update)
            cfg_init(self, *args, **kw)

        F.RBPFConfig.__init__ = cfg_patched
    if a.rule == "changed":
        F.RBPFConfig.dynamic_cells = lambda self, dg: dg.dynamic_mask(self.rate_threshold, rule="changed",
                                                                      change_rate=self.change_rate)
    fails = 0
    for t in plan.tasks:
        r = run_one(t)
        fails += not r["success"]
        print(json.dumps({"session": t.session, "run": t.run, "success": bool(r["success"]),
                          "error_m": round(float(r["error_m"]), 3)}), flush=True)
    print(f"{a.session}: prior {a.prior}, rule {a.rule}, static {a.static}, map update {a.map_update}, weight "
          f"{a.weight}: {fails} failures in {len(plan.tasks)} runs")
    return 0


if __name__ == "__main__":
    sys.path.insert(0, str(Path(__file__).resolve().parents[2]))
    sys.exit(main())

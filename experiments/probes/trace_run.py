"""Probe: the per-scan trace of one run of the tracking experiment — true pose, estimate, position and heading
error every few updates — to see *when* a failing run is lost (at the first update, or by drifting).

The run is the experiment's own (seed, start scan, 500 particles, 100 updates; the same options as
``dyngrid experiment tracking``); the probe plans in a scratch directory linked to RESULTS/cache, writes nothing
into the results directory, prints the trace and, with ``--npz``, saves the estimate per scan and the truth.

Usage::

    python experiments/probes/trace_run.py --data DAY --results experiments/results --session s01_0700 --run 44
        [--method rbpf-hmm] [--every 5] [--npz TRACE.npz] [--rbpf-prior smoothed --rbpf-dynamic changed
        --rbpf-weight objects --rbpf-static place]

On the simulated day (seed 0) with the place variant's options (``experiments/README.md``), the 7 am runs it
fails are lost at the first update: run 44 is 2.5 m and 1.3 rad off after it (true heading −0.82, estimate
0.48) and never recovers; run 17 1.2 m and 1.0 rad; MCL-GT tracks both.
"""

from __future__ import annotations

import argparse
import sys

import numpy as np

from _plan import add_day_options, add_rbpf_options, rbpf_overrides, tracking_tasks


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    add_day_options(ap)
    ap.add_argument("--run", type=int, required=True)
    ap.add_argument("--method", default="rbpf-hmm")
    ap.add_argument("--every", type=int, default=5, help="print every this many updates")
    ap.add_argument("--npz", default=None, help="write poses (per update), scan index and truth here")
    add_rbpf_options(ap, prior="stationary", dynamic="flip", weight="bz", static="map")
    a = ap.parse_args(argv)

    import dyngrid.pf.runner as runner
    from dyngrid.experiments import runs

    ov = rbpf_overrides(a, runs=a.run + 1, methods=(a.method,), sessions=(a.session,))
    with tracking_tasks(a.data, a.results, ov) as tasks:
        task = next(t for t in tasks if t.run == a.run)
        seen = {}
        run_localizer = runner.run_localizer

        def spy(loc, log, **kw):  # keep the run's result and log
            seen["res"] = res = run_localizer(loc, log, **kw)
            seen["log"] = log
            return res

        runner.run_localizer = spy
        try:
            row = runs.run_one(task)
        finally:
            runner.run_localizer = run_localizer
    res, ref = seen["res"], np.asarray(seen["log"].true_pose, dtype=np.float64)
    print(f"{a.session} run {a.run} {a.method}: start scan {row['start_scan']}, failure {row['failure']}, "
          f"mean error {row['error_m']:.2f} m {row['error_rad']:.2f} rad")
    last = len(res.poses) - 1
    for k, (i, p) in enumerate(zip(res.scan_index, res.poses)):
        if k % a.every and k != last:
            continue
        t = ref[i]
        dth = (p[2] - t[2] + np.pi) % (2 * np.pi) - np.pi
        print(f"{k:3d} scan {i:4d}  true {t[0]:6.2f} {t[1]:6.2f} {t[2]:6.2f}  estimate {p[0]:6.2f} {p[1]:6.2f} "
              f"{p[2]:6.2f}  error {np.hypot(*(p[:2] - t[:2])):5.2f} m {dth:5.2f} rad")
    if a.npz:
        np.savez(a.npz, poses=res.poses, scan_index=res.scan_index, truth=ref)
    return 0


if __name__ == "__main__":
    sys.exit(main())

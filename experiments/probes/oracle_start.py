"""Probe: the tracking experiment's RBPF-HMM runs started from the *session's own* ground truth instead of the
belief learned from the other sessions — an oracle start no learning can give, to tell the failures the start
belief causes from those the weight causes.

Each run is the experiment's own (seeds, start scans, 500 particles, 100 updates, the given ``--rbpf-*``
options, which must include ``--rbpf-prior smoothed``). Only the initial belief of the dynamic cells changes.
Where the session's ground-truth map (the MCL-GT map) knows a cell, its occupancy (0 or 1, clipped to
``[prior_clip, 1 − prior_clip]`` as every start belief is) replaces the smoothed belief; where it does not,
the smoothed belief stays. With ``--oracle none`` the runs are the committed ones (their rows to the last
digit), which checks the plan. The probe writes nothing into the results directory; it prints one line per run
(``ROW session run success error_m error_rad``) and then the failing runs as JSON.

Usage::

    python experiments/probes/oracle_start.py --data DAY --results experiments/results --session s01_0700
        [--runs 50] [--only 17,20] [--oracle truth|none] [--workers 2]
        [--rbpf-prior smoothed --rbpf-dynamic changed --rbpf-weight joint --rbpf-static place]
"""

from __future__ import annotations

import argparse
import json

from _plan import add_day_options, add_rbpf_options, add_run_options, run_patched


def _patch(oracle: str) -> None:
    """Make RBPF-HMM's start belief in this process the session's ground truth where it is known."""
    import numpy as np

    import dyngrid.experiments.runs as R

    if oracle == "none" or getattr(R._rbpf_settings, "_oracle", False):
        return
    settings = R._rbpf_settings

    def patched(task):
        fields, initial, t0 = settings(task)
        if initial is None:
            raise SystemExit("oracle_start: needs --rbpf-prior smoothed (a start belief to replace)")
        truth = np.asarray(R._map(task.day.gt_map(task.session)).prob, dtype=np.float64)
        if truth.shape != initial.shape:
            raise SystemExit(f"oracle_start: the ground-truth map of {task.session} is {truth.shape}, the start "
                             f"belief {initial.shape}")
        return fields, np.where(np.isfinite(truth), truth, initial), t0

    patched._oracle = True
    R._rbpf_settings = patched


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    add_day_options(ap, "one session, or several separated by commas")
    add_run_options(ap)
    ap.add_argument("--oracle", choices=("truth", "none"), default="truth",
                    help="start from the session's ground truth (default) or, as a check, from the committed "
                         "start")
    add_rbpf_options(ap)
    a = ap.parse_args(argv)

    def row(session, run, ok, em, er):
        print("ROW", session, run, int(ok), repr(em), repr(er), flush=True)

    fails, n = run_patched(a, _patch, a.oracle, row)
    print(json.dumps({"oracle": a.oracle, "fails": fails, "n_fail": sum(len(v) for v in fails.values()),
                      "n": n}))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

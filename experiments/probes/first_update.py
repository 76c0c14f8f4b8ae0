"""Probe: the first filter update of one tracking run — how the true pose and the particles of the start cloud
score under RBPF-HMM's scan likelihood — to see *why* a run is lost there.

The run is the experiment's own (seed, start scan, 500 particles; the same options as ``dyngrid experiment
tracking``).  At its first update the probe weighs the particle set, with particle 0 moved to the true laser
pose (local maps are still empty then, so every particle reads the same shared belief), under each
``--weights`` × ``--sigmas``, and prints: the log-likelihood at the truth, the best particle's and its offset
from the truth, how many particles score above the truth, and the best particle within 0.5 m / 0.25 rad of it.
``--beams K`` also lists the K beams on which that near particle loses most against the truth (the first
weight and σ).  The run then goes on as usual and its row's outcome is printed.  Nothing is written.

Usage::

    python experiments/probes/first_update.py --data DAY --results experiments/results --session s01_0700
        --run 44 [--weights objects,joint] [--sigmas 0.2,0.35] [--beams 15] [--rbpf-weight objects ...]

On the simulated day (seed 0) with the place variant's options, two of the 7 am runs it loses (σ = 0.2 m,
the protocol's; ``objects`` / ``joint``):

* run 44 (127 of 180 beams return nothing): the truth scores −707 / −612, above every particle; the best
  particle is 2.5 m and 1.3 rad off (−1061 / −1053), the best of the 17 within 0.5 m / 0.25 rad is 0.12 m and
  0.015 rad off and scores −1167 / −1073.  It loses 460 log-units to the truth on about 20 long returns
  (12–30 m) that graze the west wall, where 0.12 m moves the expected range by metres: no particle of the
  start cloud is inside the likelihood's peak, and the rotated one lays the wall's returns on cars the start
  belief holds;
* run 17 (162 of 180 beams return nothing): 24 / 14 particles score above the truth itself, the best 1.2 m
  and 1.0 rad off — the scan and the start belief together favour a wrong pose, whatever the sampling.

With σ = 0.35 or 0.5 m more particles score above the truth in both runs (4–5 in run 44, 163–223 in run
17): a wider kernel does not save them.
"""

from __future__ import annotations

import argparse
import dataclasses
import sys

import numpy as np

from _plan import add_day_options, add_rbpf_options, rbpf_overrides, tracking_tasks


def _laser_pose(pose, offset) -> np.ndarray:
    c, s = np.cos(pose[2]), np.sin(pose[2])
    return np.array([pose[0] + c * offset[0] - s * offset[1], pose[1] + s * offset[0] + c * offset[1],
                     pose[2] + offset[2]])


def _wrap(a):
    return (a + np.pi) % (2 * np.pi) - np.pi


def _per_beam(f, poses, ranges) -> np.ndarray:
    """(2, B) per-beam log-likelihoods of two laser poses under the filter's weight (one beam at a time)."""
    out = np.empty((poses.shape[0], ranges.size))
    for b in range(ranges.size):
        f_cos, f_sin = f.cos_a, f.sin_a
        f.cos_a, f.sin_a = f_cos[b:b + 1].copy(), f_sin[b:b + 1].copy()
        try:
            out[:, b] = f._weigh(poses, ranges[b:b + 1].copy(), f.angles[b:b + 1], None)
        finally:
            f.cos_a, f.sin_a = f_cos, f_sin
    return out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    add_day_options(ap)
    ap.add_argument("--run", type=int, required=True)
    ap.add_argument("--weights", default="objects,joint", help="RBPF-HMM weights to score the cloud under")
    ap.add_argument("--sigmas", default="0.2", help="BZ σ values [m] to score the cloud under")
    ap.add_argument("--beams", type=int, default=0, help="list the K beams the near particle loses most on")
    add_rbpf_options(ap)
    a = ap.parse_args(argv)

    import dyngrid.pf.runner as runner
    import dyngrid.rbpf.filter as F
    from dyngrid.experiments import runs

    seen: dict = {}
    weigh = F.RBPFHMM._weigh

    def spy_weigh(f, lp, ranges, angles, weights):
        if "scored" not in seen:
            seen["scored"] = True
            _score(f, weigh, lp, ranges, angles, weights, seen, a)
        return weigh(f, lp, ranges, angles, weights)

    run_localizer = runner.run_localizer

    def spy_run(loc, log, **kw):
        seen["truth"] = np.asarray(log.true_pose, dtype=np.float64)[kw.get("start", 0)]
        return run_localizer(loc, log, **kw)

    F.RBPFHMM._weigh, runner.run_localizer = spy_weigh, spy_run
    try:
        with tracking_tasks(a.data, a.results, rbpf_overrides(a, runs=a.run + 1, methods=("rbpf-hmm",),
                                                              sessions=(a.session,))) as tasks:
            row = runs.run_one(next(t for t in tasks if t.run == a.run))
    finally:
        F.RBPFHMM._weigh, runner.run_localizer = weigh, run_localizer
    print(f"{a.session} run {a.run}: start scan {row['start_scan']}, failure {row['failure']}, "
          f"mean error {row['error_m']:.2f} m {row['error_rad']:.2f} rad")
    return 0


def _score(f, weigh, lp, ranges, angles, weights, seen, a) -> None:
    truth = _laser_pose(seen["truth"], f.laser_offset)
    lp = lp.copy()
    lp[0] = truth
    d = lp[1:] - truth
    dist, dth = np.hypot(d[:, 0], d[:, 1]), np.abs(_wrap(d[:, 2]))
    near = (dist < 0.5) & (dth < 0.25)
    print(f"first update: {ranges.size} beams, {int((ranges >= f.max_range - 1e-6).sum())} return nothing; "
          f"{int(near.sum())} of {dist.size} particles within 0.5 m / 0.25 rad of the truth")
    cfg0 = f.rbpf
    first = None
    for sigma in (float(s) for s in a.sigmas.split(",")):
        for w in a.weights.split(","):
            f.rbpf = dataclasses.replace(cfg0, weight=w, sigma=sigma)
            try:
                ll = weigh(f, lp, ranges, angles, weights)
            finally:
                f.rbpf = cfg0
            j = int(np.argmax(ll[1:]))
            jn = int(np.argmax(np.where(near, ll[1:], -np.inf)))
            print(f"{w:>8} σ {sigma:4.2f}: truth {ll[0]:8.1f}  best {ll[1 + j]:8.1f} at {dist[j]:.2f} m "
                  f"{dth[j]:.2f} rad  above the truth {int((ll[1:] > ll[0]).sum()):3d}  best near {ll[1 + jn]:8.1f} "
                  f"at {dist[jn]:.2f} m {dth[jn]:.2f} rad")
            if first is None:
                first = (w, sigma, 1 + jn)
    if a.beams and first is not None:
        w, sigma, jn = first
        f.rbpf = dataclasses.replace(cfg0, weight=w, sigma=sigma)
        try:
            two = np.ascontiguousarray(lp[[0, jn]])
            per = _per_beam(f, two, ranges)
            exp = f.expected_ranges(two)
        finally:
            f.rbpf = cfg0
        loss = per[0] - per[1]
        print(f"the near particle ({w}, σ {sigma}) loses {loss.sum():.1f} in all; its {a.beams} worst beams:")
        for b in np.argsort(loss)[::-1][:a.beams]:
            print(f"  beam {b:3d} bearing {angles[b]:6.2f}  z {ranges[b]:6.2f}  expected at the truth "
                  f"{exp[0, b]:6.2f}, at the particle {exp[1, b]:6.2f}  log-lik {per[0, b]:7.2f} / {per[1, b]:7.2f}")


if __name__ == "__main__":
    sys.exit(main())

"""Probe: cells moved through per beam by MCL's exact caster and by RBPF-HMM's candidate pass, on the same
particle poses — what bounds the marginal, objects and joint weights' speed from below.

MCL's caster (:func:`dyngrid.grid.raycast.cast_fan_exact`) stops a beam at its first obstacle or where any
farther expected range gives the Blake–Zisserman floor (z + ``bz_floor_distance``). The candidate pass of the
marginal, objects and joint weights (:func:`dyngrid.rbpf.kernels.cast_fan_stops`) goes on through every
dynamic cell up to z + 1.5·d_c, stopping only at a static obstacle. Both move by the same
:func:`~dyngrid.grid.raycast._lane_advance` (one jump or one grid step), so a move costs the same in both, and
the ratio of moves is the least the pass costs relative to an MCL update before a single belief is looked up.
The poses are those of :mod:`benchmarks.bench_rbpf`'s filters (the same seed, session, map and dynamic
grid), after each of its first ten updates; the next scan gives the ranges.

Usage::

    python experiments/probes/pass_moves.py --data DAY --dynamic experiments/results/cache/dynamic/s06_1200.npz
        [--static-source place] [--dynamic-rule changed] [--session 5]
"""

from __future__ import annotations

import argparse
import json
import math
from pathlib import Path

import numpy as np
from numba import njit

from dyngrid.grid.raycast import _lane_advance, _lane_start


@njit(cache=False)
def moves_per_beam(flat, dyn, stride, poses, geom, cos_a, sin_a, lim_t, max_t, through_dynamic):
    """Mean number of moves per beam of the poses' fans: to the first stop cell (``through_dynamic`` False, the
    MCL caster) or to the first static one (True, the candidate pass), at most to ``lim_t[j]`` [cells]."""
    inv = 1.0 / geom[2]
    moves = 0
    for p in range(poses.shape[0]):
        gx = (poses[p, 0] - geom[0]) * inv
        gy = (poses[p, 1] - geom[1]) * inv
        ct = math.cos(poses[p, 2])
        st = math.sin(poses[p, 2])
        i_s = np.int64((int(gy) + 1) * stride + int(gx) + 1)
        for j in range(cos_a.size):
            c, s, i, bx, by, tx, ty, vx, vy, sx, sy, ox, oy = _lane_start(stride, gx, gy, ct, st, cos_a[j],
                                                                         sin_a[j])
            v = flat[i_s]
            t = 0.0
            while not (v == 255 or t >= max_t or t > lim_t[j]):
                if v == 0 and (not through_dynamic or dyn[i] < 0):
                    break
                v, t, i, bx, by, tx, ty = _lane_advance(flat, stride, gx, gy, c, s, v, t, i, bx, by, tx, ty, vx,
                                                        vy, sx, sy, ox, oy)
                moves += 1
    return moves / (poses.shape[0] * cos_a.size)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--data", required=True, help="day directory of 'dyngrid simulate parking-lot'")
    ap.add_argument("--dynamic", required=True, help="learned dynamic grid .npz")
    ap.add_argument("--static-source", default="place", choices=("map", "learned", "place"))
    ap.add_argument("--dynamic-rule", default="changed", choices=("flip", "changed"))
    ap.add_argument("--session", type=int, default=5)
    a = ap.parse_args(argv)

    from dyngrid.grid.raycast import RayCaster
    from dyngrid.hmm.dynamic_grid import load_dynamic
    from dyngrid.io.carmen import read_scanlog
    from dyngrid.io.mapserver import load_map
    from dyngrid.pf.mcl import MCLConfig
    from dyngrid.rbpf import kernels as K
    from dyngrid.rbpf.filter import RBPFHMM, RBPFConfig, SharedBelief
    from dyngrid.sensors.robust import bz_floor_distance

    day = Path(a.data)
    man = json.loads((day / "manifest.json").read_text())
    prior = load_map(day / man["sessions"][len(man["sessions"]) // 2]["map"])  # as the bench: midday GT map
    log = read_scanlog(day / man["sessions"][a.session]["log"])
    dg = load_dynamic(a.dynamic)
    cfg = RBPFConfig(weight="joint", dynamic_rule=a.dynamic_rule, static_source=a.static_source)
    place = load_map(day / man["static_map"]) if a.static_source == "place" else None
    shared = SharedBelief(prior, dg.entry_rate, dg.exit_rate, dg.stationary, config=cfg,
                          dynamic=cfg.dynamic_cells(dg, place), static_prob=cfg.static_prob(dg, place))
    caster = RayCaster(prior, threshold=0.6, max_range=log.laser.max_range)
    stride = shared.shape[1] + 2
    inv_sigma2 = 1.0 / cfg.sigma ** 2
    floor = bz_floor_distance(inv_sigma2, cfg.d_c ** 2 * inv_sigma2)
    step = max(1, len(log) // 18)  # the bench's scan spacing (15 timed updates + 3)
    for mode, n in (("tracking", 500), ("global", 10_000)):
        rb = RBPFHMM(shared, log.laser.angles, log.laser.max_range, log.laser.offset,
                     config=MCLConfig(particles=n, update_min_d=0.0, update_min_a=0.0), rbpf=cfg,
                     rng=np.random.default_rng(7))
        if mode == "tracking":
            rb.init_gaussian(log.true_pose[0], np.diag([1.0, 1.0, 0.5]))
        else:
            rb.init_uniform()
        mcl, rbpf = [], []
        for k in range(10):
            rb.update(log.odom[k * step], log.ranges[k * step], t=float(log.timestamps[k * step]))
            poses = rb.laser_poses()
            z = np.minimum(np.asarray(log.ranges[(k + 1) * step], dtype=np.float64), rb.max_range)
            _, inv, max_t, _, _, cut_t = K._scan_constants(rb.geom, z, cfg.d_c ** 2 * inv_sigma2, cfg.d_c)
            lim = np.minimum(max_t, (z + floor) * inv)
            mcl.append(moves_per_beam(caster.code.ravel(), shared.dyn, stride, poses, caster.geom, rb.cos_a,
                                      rb.sin_a, lim, max_t, False))
            rbpf.append(moves_per_beam(rb._code_marginal().ravel(), shared.dyn, stride, poses, rb.geom, rb.cos_a,
                                       rb.sin_a, cut_t, max_t, True))
        print(f"{mode:8s} N={n:6d}: moves per beam, MCL caster {np.mean(mcl):.1f}, candidate pass "
              f"{np.mean(rbpf):.1f} ({a.static_source} / {a.dynamic_rule}): {np.mean(rbpf) / np.mean(mcl):.2f}x")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

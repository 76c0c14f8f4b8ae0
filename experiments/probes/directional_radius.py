"""Probe: how many moves would the marginal / objects weight's traversal save with a *directional* free radius?

The candidate pass (:func:`dyngrid.rbpf.kernels.cast_fan_stops`) jumps by a cell's isotropic free radius — the
distance to the nearest stop cell in any direction — and takes single Amanatides–Woo steps where that radius
is under one cell.  Beside a car's outline every cell is such a step, though the beam may be moving away from
the car.  A directional radius keeps, per cell and per sector of ``--sectors`` directions, the smallest
square-to-square distance to a stop cell that some ray from the cell with a direction in the sector can
reach (the angular hull of the two squares' Minkowski difference), up to ``--reach`` cells.  A jump of that
length never enters a stop cell, so the candidates and their entry parameters stay those of the plain
traversal — the probe checks this beam by beam — and only the moves between them go.  One exception is not
excluded by construction: the traversal also records the candidate at its first position beyond the cut
(z + 1.5 d_c) when it steps into it, and whether it does depends on where its last jump landed.  A kernel
built on this would record only candidates entered at or before the cut (in both the two-pass weight and
the cell-by-cell trace: they add less than ε^2.25 each), which changes the weights in the last bits, so the
committed variant rows would have to be run again.

The probe builds the filter as ``benchmarks/bench_rbpf.py`` does (the simulated day, the learned grid of a
session, the place variant's options by default), runs a few updates, then traces every beam of every
particle both ways in one scalar loop and prints the moves per beam; then it times each way alone (one beam
at a time, one thread, the field as float32 per framed cell and sector): per-move costs, not the speed of a
four-lane kernel.  That kernel is on the git branch ``directional`` (16 sectors, uint8): its candidate pass
was 1.25× (marginal weight) to 1.6× (place options) faster at 10,000 particles, and the whole update's ratio
to MCL did not change beyond the bench's noise, so it was not merged.

Usage::

    python experiments/probes/directional_radius.py --data DAY --dynamic RESULTS/cache/dynamic/s06_1200.npz
        [--session 5] [--updates 6] [--global] [--sectors 32] [--reach 24]
        [--weight objects --dynamic-rule changed --static-source place]

On the simulated day (seed 0), session s06, 500 particles, 180 beams (thirteenth session; on every beam the
candidates equal the plain traversal's, cells and entry parameters):

==================================================  =====  ====================================  ====================
setting                                             plain  moves per beam, 16 / 32 / 64 sectors  scalar time, 16 / 32
==================================================  =====  ====================================  ====================
place options, tracking (after 6 updates)           38.9   21.1 / 20.2 / 19.6                    1.48× / 1.54× faster
place options, ``--global`` (first update)          30.2   15.8 / 15.2 / –                       1.56× / –
``--weight marginal --static-source map --global``  12.0   5.0 / 4.9 / –                         1.42× / 1.38×
==================================================  =====  ====================================  ====================

5.4 (tracking) and 3.2 (global) of the moves are candidates.  The field (uint8 quarter cells) would take
16 sectors × 470 × 380 bytes = 2.9 MB; the brute-force build here takes about 2.6 s, once per code.
"""

from __future__ import annotations

import argparse
import json
import math
import time
from pathlib import Path

import numpy as np
from numba import njit

from dyngrid.grid.raycast import _cell_entry, _exact_advance, _exact_start, ray_direction


@njit(cache=False)
def directional_field(mask, sectors, reach):
    """``R[y, x, s]`` [cells]: the smallest square-to-square distance from cell (x, y) to a ``mask`` cell that a
    ray from the cell with a direction in sector ``s`` (``[s, s + 1)·2π/sectors``) can reach; ``reach`` if none
    within ``reach`` cells."""
    H, W = mask.shape
    R = np.full((H, W, sectors), float(reach))
    two_pi = 2.0 * math.pi
    w = two_pi / sectors
    for my in range(H):
        for mx in range(W):
            if not mask[my, mx]:
                continue
            for cy in range(max(0, my - reach), min(H, my + reach + 1)):
                for cx in range(max(0, mx - reach), min(W, mx + reach + 1)):
                    dx = mx - cx
                    dy = my - cy
                    ex = max(abs(dx) - 1, 0)
                    ey = max(abs(dy) - 1, 0)
                    d = math.sqrt(ex * ex + ey * ey)
                    if d >= reach:
                        continue
                    if abs(dx) <= 1 and abs(dy) <= 1:  # touching squares: every direction
                        for s in range(sectors):
                            R[cy, cx, s] = min(R[cy, cx, s], d)
                        continue
                    # directions from a point of cell c to a point of cell m: the 2 x 2 square at (dx, dy)
                    base = math.atan2(dy, dx)
                    a0 = 1e9
                    a1 = -1e9
                    for ux in (-1.0, 1.0):
                        for uy in (-1.0, 1.0):
                            a = (math.atan2(dy + uy, dx + ux) - base + math.pi) % two_pi - math.pi
                            a0 = min(a0, a)
                            a1 = max(a1, a)
                    for k in range(int(math.floor((base + a0) / w)), int(math.floor((base + a1) / w)) + 1):
                        s = k % sectors
                        R[cy, cx, s] = min(R[cy, cx, s], d)
    return R


@njit(cache=False)
def trace_both(code, dyn, R, lp, cos_a, sin_a, cut_t, geom, W, H, max_t, modes, out):
    """Trace every beam the plain way (mode 0) and with directional jumps (mode 1), the modes in ``modes``;
    ``R`` (framed cells, sectors) float32.  ``out`` = [plain moves, directional moves, beams, beams whose
    candidates (cells and entry parameters) differ, candidates]."""
    stride = W + 2
    sectors = R.shape[1]
    w = 2.0 * math.pi / sectors
    inv = 1.0 / geom[2]
    rt = np.empty((2, 64))
    ri = np.empty((2, 64), np.int64)
    nr = np.zeros(2, np.int64)
    for p in range(lp.shape[0]):
        gx = (lp[p, 0] - geom[0]) * inv
        gy = (lp[p, 1] - geom[1]) * inv
        if not (gx >= 0.0 and gx < W and gy >= 0.0 and gy < H):
            continue
        ct = math.cos(lp[p, 2])
        st = math.sin(lp[p, 2])
        for b in range(cos_a.size):
            c, s = ray_direction(ct, st, cos_a[b], sin_a[b])
            sec = int((math.atan2(s, c) % (2.0 * math.pi)) / w) % sectors
            for mode in modes:
                idx, bx, by, tx, ty, invx, invy, stepx, stepy = _exact_start(stride, gx, gy, c, s)
                v = code[idx]
                t = 0.0
                n = 0
                moves = 0
                while True:
                    if v == 0:
                        if n < 64:
                            rt[mode, n] = t
                            ri[mode, n] = idx
                        n += 1
                        if dyn[idx] < 0:
                            break
                    if t > cut_t[b]:
                        break
                    moves += 1
                    if mode == 1 and v != 0:
                        dj = R[idx, sec] - 1e-6
                        if dj > 1.0 and dj > (v - 1) * 0.25:  # a longer jump than the isotropic one
                            t2 = t + dj
                            if t2 >= max_t:
                                break
                            px = gx + t2 * c
                            py = gy + t2 * s
                            if not (px >= 0.0 and px < W and py >= 0.0 and py < H):
                                break
                            t = t2
                            jx = int(px)
                            jy = int(py)
                            idx = np.uint64((jy + 1) * stride + jx + 1)
                            bx, by, tx, ty = _cell_entry(jx, jy, gx, gy, invx, invy, stepx, stepy)
                            v = code[idx]
                            continue
                    done, r, v, t, idx, bx, by, tx, ty = _exact_advance(code, stride, W, H, gx, gy, c, s, max_t, v,
                                                                        t, idx, bx, by, tx, ty, invx, invy, stepx,
                                                                        stepy)
                    if done and r >= max_t:
                        break
                nr[mode] = n
                out[mode] += moves
            out[2] += 1
            out[4] += nr[0]
            same = len(modes) < 2 or nr[0] == nr[1]
            if same:
                for m in range(min(nr[0], 64) if len(modes) == 2 else 0):
                    if rt[0, m] != rt[1, m] or ri[0, m] != ri[1, m]:
                        same = False
            if not same:
                out[3] += 1


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--data", required=True, help="day directory of 'dyngrid simulate parking-lot'")
    ap.add_argument("--dynamic", required=True, help="learned dynamic grid .npz")
    ap.add_argument("--session", type=int, default=5, help="session index whose scans are used")
    ap.add_argument("--map-session", type=int, default=6, help="session whose ground-truth map is the prior")
    ap.add_argument("--updates", type=int, default=6)
    ap.add_argument("--global", dest="global_", action="store_true", help="a uniform cloud, one update")
    ap.add_argument("--sectors", type=int, default=32)
    ap.add_argument("--reach", type=int, default=24, help="cells")
    ap.add_argument("--weight", default="objects")
    ap.add_argument("--dynamic-rule", default="changed")
    ap.add_argument("--static-source", default="place")
    a = ap.parse_args(argv)

    from dyngrid.hmm.dynamic_grid import load_dynamic
    from dyngrid.io.carmen import read_scanlog
    from dyngrid.io.mapserver import load_map
    from dyngrid.pf.mcl import MCLConfig
    from dyngrid.rbpf.filter import RBPFHMM, RBPFConfig, SharedBelief

    day = Path(a.data)
    man = json.loads((day / "manifest.json").read_text())
    prior = load_map(day / man["sessions"][a.map_session]["map"])
    log = read_scanlog(day / man["sessions"][a.session]["log"])
    dg = load_dynamic(a.dynamic)
    place = load_map(day / man["static_map"]) if man.get("static_map") else None
    rbcfg = RBPFConfig(weight=a.weight, dynamic_rule=a.dynamic_rule, static_source=a.static_source)
    shared = SharedBelief(prior, dg.entry_rate, dg.exit_rate, dg.stationary, config=rbcfg,
                          dynamic=rbcfg.dynamic_cells(dg, place), static_prob=rbcfg.static_prob(dg, place))
    rb = RBPFHMM(shared, log.laser.angles, log.laser.max_range, log.laser.offset,
                 config=MCLConfig(particles=500, update_min_d=0.0, update_min_a=0.0), rbpf=rbcfg,
                 rng=np.random.default_rng(7))
    if a.global_:
        rb.init_uniform()
    else:
        rb.init_gaussian(log.true_pose[0], np.diag([1.0, 1.0, 0.5]))
    step = max(1, len(log) // 18)
    i = 0
    for k in range(1 if a.global_ else a.updates):
        i = k * step
        rb.update(log.odom[i], log.ranges[i], float(log.timestamps[i]))
    lp = rb.laser_poses()
    r, cos_a, sin_a = rb._weighed_beams(log.ranges[i])
    code = rb._code_marginal()
    H, W = prior.shape
    geom = rb.geom
    max_t = geom[3] / geom[2]
    cut_t = (r + 1.5 * rbcfg.d_c) / geom[2]
    field = directional_field(code[1:-1, 1:-1] == 0, a.sectors, a.reach)
    R = np.zeros(((H + 2) * (W + 2), a.sectors), np.float32)  # framed cells (the frame: no jump)
    R.reshape(H + 2, W + 2, a.sectors)[1:-1, 1:-1] = field
    flat = code.ravel()
    out = np.zeros(5)
    trace_both(flat, shared.dyn, R, lp, cos_a, sin_a, cut_t, geom, W, H, max_t, (0, 1), out)
    nb = out[2]
    print(f"{int(nb)} beams: plain {out[0] / nb:.1f} moves per beam, directional ({a.sectors} sectors) "
          f"{out[1] / nb:.1f}; {out[4] / nb:.2f} candidates per beam; beams whose candidates differ: "
          f"{int(out[3])}")
    ms = []
    for modes in ((0,), (1,)):  # one beam at a time, one thread: per-move costs, not the lanes' speed
        ts = []
        for _ in range(5):
            t0 = time.perf_counter()
            trace_both(flat, shared.dyn, R, lp, cos_a, sin_a, cut_t, geom, W, H, max_t, modes, np.zeros(5))
            ts.append(time.perf_counter() - t0)
        ms.append(1e3 * float(np.median(ts[1:])))
    print(f"scalar traversal, median of 4: plain {ms[0]:.1f} ms, directional {ms[1]:.1f} ms "
          f"({ms[0] / ms[1]:.2f}x)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

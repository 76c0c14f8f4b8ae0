"""Plain, obviously correct reference versions of the experiment harness' arithmetic (for the tests)."""

from __future__ import annotations

import math

import numpy as np


def update_schedule(odom, start, stop, min_d, min_a):
    """Scans where AMCL's rule updates: first scan, then translation ≥ min_d or |Δθ| ≥ min_a since the last."""
    out, last = [], None
    for i in range(start, stop):
        x, y, t = (float(v) for v in odom[i])
        if last is None:
            out.append(i)
            last = (x, y, t)
            continue
        dt = (t - last[2] + math.pi) % (2 * math.pi) - math.pi
        if math.sqrt((x - last[0]) ** 2 + (y - last[1]) ** 2) >= min_d or abs(dt) >= min_a:
            out.append(i)
            last = (x, y, t)
    return out


def pooled_squared_errors(samples_per_run):
    """Mean and (population) variance of the squared errors of all runs' samples concatenated."""
    allv = np.concatenate([np.asarray(s, dtype=float) ** 2 for s in samples_per_run])
    return float(allv.mean()), float(allv.var()), int(allv.size)


def experience_failure(ok_counts, n):
    """Fraction of runs with fewer than ``n`` successful localizers."""
    return sum(1 for k in ok_counts if k < n) / len(ok_counts)

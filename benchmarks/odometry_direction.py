"""The odometry direction check (:mod:`dyngrid.pf.odomcheck`) against the corrected poses of the real logs.

For every log in the data directory, steps are taken as the real-log defaults' filter takes them (every
0.1 m or 0.1 rad of odometry, 60 beams of each scan); each step is checked with the default
:class:`~dyngrid.pf.odomcheck.DirectionCheckConfig`.  A step is *reversed in truth* when the corrected poses
move by more than 0.05 m against the odometry's direction.  Writes the counts (found, missed, flipped
wrongly) and the time per check as JSON.

    python benchmarks/odometry_direction.py [--data ../shared/data] [--out benchmarks/results/odometry_direction.json]
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import sys
import time
from pathlib import Path

import numpy as np

LOGS = {"intel": ("intel-lab", "intel.clf.bz2", "intel-corrected.log.gz"),
        "fr079": ("fr079", "fr079.clf.bz2", "fr079-corrected.log.gz")}


def check_log(raw: Path, corrected: Path, beams: int = 60, min_d: float = 0.1, min_a: float = 0.1) -> dict:
    from dyngrid.geometry import ominus
    from dyngrid.io.carmen import read_scanlog
    from dyngrid.io.reference import load_reference
    from dyngrid.pf.mcl import moved_enough
    from dyngrid.pf.odomcheck import DirectionCheck
    from dyngrid.sensors.beam import subsample_beams

    log = read_scanlog(raw)
    ref = load_reference(corrected, log)
    idx = subsample_beams(log.num_beams, beams)
    chk = DirectionCheck(log.laser.angles[idx], log.laser.max_range, log.laser.offset)
    counts = {"steps": 0, "checked": 0, "reversed_in_truth": 0, "found": 0, "missed": 0, "flipped_wrongly": 0}
    times = []
    last = None
    for k in range(len(log)):
        if not moved_enough(None if last is None else log.odom[last], log.odom[k], min_d, min_a):
            continue
        if last is None:
            last = k
            continue
        counts["steps"] += 1
        u = ominus(log.odom[last], log.odom[k])
        have = np.isfinite(ref[k]).all() and np.isfinite(ref[last]).all()
        t = ominus(ref[last], ref[k]) if have else None
        n0 = chk.checked
        tic = time.perf_counter()
        out = chk.step(log.odom[last], log.odom[k], log.ranges[last][idx], log.ranges[k][idx])
        if chk.checked > n0:
            times.append((time.perf_counter() - tic) * 1e3)
        said = not np.allclose(out, log.odom[k])
        truth = t is not None and t[0] * u[0] < 0 and abs(t[0]) > 0.05 and np.hypot(u[0], u[1]) >= chk.config.min_trans
        counts["reversed_in_truth"] += int(truth)
        counts["found"] += int(truth and said)
        counts["missed"] += int(truth and not said)
        counts["flipped_wrongly"] += int(said and not truth)
        last = k
    counts["checked"] = chk.checked
    counts["check_ms_median"] = float(np.median(times)) if times else None
    counts["check_ms_p90"] = float(np.percentile(times, 90)) if times else None
    return counts


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--data", default="../shared/data", help="directory with intel-lab/ and fr079/")
    ap.add_argument("--out", default="benchmarks/results/odometry_direction.json")
    a = ap.parse_args(argv)
    data = Path(a.data)
    res = {"machine": {"cpus": os.cpu_count(), "platform": platform.platform(), "python": platform.python_version(),
                       "load_average": os.getloadavg()}, "logs": {}}
    for name, (sub, raw, cor) in LOGS.items():
        if not (data / sub / raw).exists():
            print(f"{name}: {data / sub / raw} not found, skipped", file=sys.stderr)
            continue
        r = check_log(data / sub / raw, data / sub / cor)
        res["logs"][name] = r
        print(f"{name}: {r['checked']} steps checked, {r['reversed_in_truth']} reversed in truth: {r['found']} found, "
              f"{r['missed']} missed, {r['flipped_wrongly']} forward steps flipped; {r['check_ms_median']:.2f} ms "
              f"median per check")
    out = Path(a.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(json.dumps(res, indent=2))
    print(f"wrote {out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())

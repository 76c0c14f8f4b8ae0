"""A changing place dyngrid was not developed on: a 60 m × 40 m storage hall whose crate stacks come and go.

Writes a world file for ``dyngrid simulate world`` (default ``maps/storage_hall.yaml``): walls with a loading
door, six pillars, nine rows of 1.2 m crate stacks along five robot lanes (a slot holds a stack with
probability 0.7; a stack stays all day with probability 0.35, else it is there for 1–6 h from a time drawn in
5:00–17:00), a 12 m laser, and eight sessions from 7:00 to 18:00.  The committed file is the one of the
default seed, and ``maps/storage_hall_busy.yaml`` the one with ``--fill 0.9 --permanent 0.1`` (269 stacks, 29
of them there all day)::

    python experiments/storage_hall.py [--seed 3] [--fill 0.7] [--permanent 0.35] [--out maps/storage_hall.yaml]
    dyngrid simulate world maps/storage_hall.yaml --out /tmp/dyngrid-hall --seed 0
    dyngrid experiment tracking --data /tmp/dyngrid-hall --out experiments/results/hall --runs 5

(docs/experiments.md, *A place dyngrid was not developed on*).
"""

from __future__ import annotations

import argparse
import sys

import numpy as np

LANES_Y = (2.0, 10.0, 18.0, 26.0, 34.0)  # the robot's lanes [m]
ROWS_Y = (5.0, 6.4, 13.6, 15.0, 21.6, 23.0, 29.6, 31.0, 37.6)  # centres of the crate rows [m]
SESSIONS = (7, 8, 9, 10, 12, 14, 16, 18)  # hours


def world(seed: int, fill: float = 0.7, permanent: float = 0.35) -> str:
    """The world YAML text for ``seed``: a slot holds a stack with probability ``fill``, a stack stays all day
    with probability ``permanent``."""
    rng = np.random.default_rng(seed)
    opts = f"--seed {seed}" + (f" --fill {fill} --permanent {permanent}" if (fill, permanent) != (0.7, 0.35) else "")
    out = [f"# A storage hall (python experiments/storage_hall.py {opts}); 60 m x 40 m, crate stacks that",
           "# come and go over the day.  Units: metres; times: seconds since midnight.",
           "name: storage-hall", "bounds: [-0.5, -0.5, 60.5, 40.5]", "resolution: 0.1", "static:",
           "  - {name: wall-s, polygon: [[-0.3, -0.3], [60.3, -0.3], [60.3, 0.0], [-0.3, 0.0]]}",
           "  - {name: wall-n, polygon: [[-0.3, 40.0], [60.3, 40.0], [60.3, 40.3], [-0.3, 40.3]]}",
           "  - {name: wall-w, polygon: [[-0.3, 0.0], [0.0, 0.0], [0.0, 40.0], [-0.3, 40.0]]}",
           "  - {name: wall-e1, polygon: [[60.0, 0.0], [60.3, 0.0], [60.3, 18.0], [60.0, 18.0]]}",
           "  - {name: wall-e2, polygon: [[60.0, 22.0], [60.3, 22.0], [60.3, 40.0], [60.0, 40.0]]}"]
    for k, x in enumerate((15.0, 30.0, 45.0)):
        out.append(f"  - {{name: pillar-{k}a, circle: {{center: [{x}, 13.0], radius: 0.3}}}}")
        out.append(f"  - {{name: pillar-{k}b, circle: {{center: [{x}, 27.0], radius: 0.3}}}}")
    out.append("semi_static:")
    n = 0
    for row_y in ROWS_Y:
        for x in np.arange(3.0, 57.1, 1.6):
            if rng.random() < 1.0 - fill:
                continue
            if rng.random() < permanent:
                present = [[0, 86400]]
            else:
                a = rng.uniform(5.0, 17.0) * 3600.0
                present = [[round(a), round(min(a + rng.uniform(1.0, 6.0) * 3600.0, 86400.0))]]
            out.append(f"  - {{name: crate-{n}, rectangle: {{center: [{x:.2f}, {row_y:.2f}], size: [1.2, 1.2]}}, "
                       f"present: {present}}}")
            n += 1
    route = []
    for i, y in enumerate(LANES_Y):
        route += [[2.0, y], [58.0, y]] if i % 2 == 0 else [[58.0, y], [2.0, y]]
    out += ["dynamic: []", "robot:", "  speed: 0.8", "  turn_rate: 0.8",
            "  route: [" + ", ".join(f"[{x}, {y}]" for x, y in route) + "]",
            "laser: {beams: 180, fov_deg: 180, max_range: 12.0, sigma: 0.02, p_dropout: 0.005, "
            "p_spurious: 0.002, rate_hz: 5.0}",
            "odometry: {trans_scale_error: 0.01, rot_scale_error: 0.005, drift_per_m: 0.0005}", "sessions:"]
    out += [f'  - {{name: s{h:02d}00, start: "{h:02d}:00"}}' for h in SESSIONS]
    return "\n".join(out) + "\n"


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--seed", type=int, default=3)
    ap.add_argument("--fill", type=float, default=0.7, help="probability that a slot holds a stack (default 0.7)")
    ap.add_argument("--permanent", type=float, default=0.35,
                    help="probability that a stack stays all day (default 0.35)")
    ap.add_argument("--out", default="maps/storage_hall.yaml")
    a = ap.parse_args(argv)
    with open(a.out, "w") as f:
        f.write(world(a.seed, a.fill, a.permanent))
    print(f"wrote {a.out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())

"""One MCL update at 10,000 particles × 180 beams (Blake–Zisserman beam model) against the Nav2 AMCL core.

Same map, same scans and odometry, same initial Gaussian, particles and beams, in the same run; the AMCL side
is the PyPI ``amcl`` package (Nav2 AMCL's C core with nanobind bindings; ``pip install amcl``, optional).
Map and scans: the Intel lab (map built from ``intel-corrected.log.gz`` at 0.05 m, raw ``intel.clf.bz2``
scans) when ``../shared/data`` is found, else a procedural office map with simulated scans.  See
:func:`dyngrid.pf.bench.bench_filter` for every setting.

Usage::

    python benchmarks/bench_filter.py [--particles 10000] [--beams 180] [--scans 12] [--no-amcl]
                                      [--json benchmarks/results/bench_filter.json]
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--particles", type=int, default=10000)
    ap.add_argument("--beams", type=int, default=180)
    ap.add_argument("--scans", type=int, default=12)
    ap.add_argument("--threads", type=int, default=None)
    ap.add_argument("--no-amcl", action="store_true")
    ap.add_argument("--json", default="benchmarks/results/bench_filter.json")
    args = ap.parse_args(argv)
    from dyngrid.cli.main import main as dyngrid_main

    Path(args.json).parent.mkdir(parents=True, exist_ok=True)
    cmd = ["bench", "filter", "--particles", str(args.particles), "--beams", str(args.beams), "--scans",
           str(args.scans), "--json", args.json]
    if args.threads:
        cmd += ["--threads", str(args.threads)]
    if args.no_amcl:
        cmd.append("--no-amcl")
    return dyngrid_main(cmd)


if __name__ == "__main__":
    raise SystemExit(main())

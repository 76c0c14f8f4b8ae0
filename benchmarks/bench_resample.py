"""Systematic (low-variance) resampling time against N: O(N) (log–log slope ≈ 1).

For reference: Nav2 AMCL's ``pf_update_resample`` draws each new sample by a linear search of the cumulative
weights, O(N²), about 40 ms at 10,000 particles.  Reported per N: wall time of the checked front
(``dyngrid.pf.resample.systematic_resample``) and CPU time of the kernel alone (steady on a shared machine).

Usage::

    python benchmarks/bench_resample.py [--repeats 9] [--json benchmarks/results/bench_resample.json]
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=9)
    ap.add_argument("--json", default="benchmarks/results/bench_resample.json")
    args = ap.parse_args(argv)
    from dyngrid.cli.main import main as dyngrid_main

    Path(args.json).parent.mkdir(parents=True, exist_ok=True)
    return dyngrid_main(["bench", "resample", "--repeats", str(args.repeats), "--json", args.json])


if __name__ == "__main__":
    raise SystemExit(main())

"""Global localization on the Intel lab over several seeds: plain MCL and augmented MCL (recovery).

Runs ``dyngrid localize`` (in process) on the raw ``intel.clf.bz2`` against the map built from
``intel-corrected.log.gz``, 10,000 particles, 30 beams, scans 300-900, likelihood tempered to p^0.02 (the
README's global-localization command), once per seed and variant, and tabulates converged / success (1 m,
0.5 rad) / final error / injected particles.  Each run's STATS.json goes to ``--work`` and a run whose file is
there is not repeated (the table can be built in several parts).

Usage::

    python benchmarks/intel_global.py [--data DIR/intel-lab] [--seeds 1-10]
                                      [--variants plain,recovery] [--work /tmp/dyngrid-intel-global]
                                      [--json benchmarks/results/intel_global.json]
"""

from __future__ import annotations

import argparse
import json
import os
import sys
from pathlib import Path

HERE = Path(__file__).resolve().parent
VARIANTS = {"plain": [], "recovery": ["--recovery", "0.001,0.1"]}
#: Plain MCL (Probabilistic Robotics Table 8.2): no adaptive tempering, no contaminated odometry noise, the
#: weighted mean as the estimate (the localize defaults for robots' logs switch these on, dyngrid.pf.defaults).
COMMON = ["--method", "mcl", "--mode", "global", "--particles", "10000", "--beams", "30", "--start", "300",
          "--stop", "900", "--likelihood-scale", "0.02", "--alphas", "0.2,0.05,0.02,0.05",
          "--ess-target", "0", "--motion-outliers", "0,1", "--estimate", "mean"]


def seeds_of(text: str) -> list[int]:
    out = []
    for part in text.split(","):
        a, _, b = part.partition("-")
        out += list(range(int(a), int(b) + 1)) if b else [int(a)]
    return out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--data", default=None, help="the intel-lab directory (default: $DYNGRID_DATA/intel-lab or "
                                               "../shared/data/intel-lab)")
    ap.add_argument("--seeds", default="1-10")
    ap.add_argument("--variants", default="plain,recovery")
    ap.add_argument("--work", default="/tmp/dyngrid-intel-global")
    ap.add_argument("--json", default=str(HERE / "results" / "intel_global.json"))
    args = ap.parse_args(argv)

    from dyngrid.cli.main import main as cli

    if args.data is None:
        from dyngrid.pf.bench import find_data_dir

        root = find_data_dir()
        if root is None:
            raise SystemExit("intel-lab data not found (--data DIR or $DYNGRID_DATA)")
        args.data = str(root / "intel-lab")
    data, work = Path(args.data), Path(args.work)
    work.mkdir(parents=True, exist_ok=True)
    m = work / "intel.yaml"
    if not m.exists():
        if cli(["map", str(data / "intel-corrected.log.gz"), "--out", str(m)]) != 0:
            return 1
    rows = []
    for variant in args.variants.split(","):
        for seed in seeds_of(args.seeds):
            st_path = work / f"seed{seed}_{variant}.json"
            cmd = ["localize", str(data / "intel.clf.bz2"), "--map", str(m), "--reference",
                   str(data / "intel-corrected.log.gz"), *COMMON, *VARIANTS[variant], "--seed", str(seed),
                   "--out", str(work / f"seed{seed}_{variant}.tum"), "--stats", str(st_path)]
            if not st_path.exists():
                print("dyngrid " + " ".join(cmd), file=sys.stderr, flush=True)
                if cli(cmd) != 0:
                    return 1
            st = json.loads(st_path.read_text())
            rows.append({"variant": variant, "seed": seed, "converged": st["converged"], "success": st["success"],
                         "final_error_m": st["final_error_m"], "final_error_rad": st["final_error_rad"],
                         "injected_particles": st.get("injected_particles", 0),
                         "update_ms_median": st["update_ms_median"]})
            r = rows[-1]
            print(f"{variant:9s} seed {seed:2d}: converged {r['converged']!s:5s} success {r['success']!s:5s} "
                  f"final {r['final_error_m']:6.2f} m  injected {r['injected_particles']}")
    summary = {v: f"{sum(r['success'] for r in rows if r['variant'] == v)}/"
                  f"{sum(r['variant'] == v for r in rows)}" for v in args.variants.split(",")}
    print("success:", summary)
    out = {"command": "python benchmarks/intel_global.py " + " ".join(argv if argv is not None else sys.argv[1:]),
           "localize_args": COMMON, "variants": VARIANTS, "machine": {"cpus": os.cpu_count()},
           "success": summary, "runs": rows}
    Path(args.json).parent.mkdir(parents=True, exist_ok=True)
    Path(args.json).write_text(json.dumps(out, indent=1) + "\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

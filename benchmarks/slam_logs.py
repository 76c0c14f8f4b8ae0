"""Benchmark: ``dyngrid slam --method graph`` over every log in the data directory and its variants.

Usage::

    python benchmarks/slam_logs.py [--data DIR] [--work DIR] [--logs intel,fr079] [--variants all|none|a,b]
                                   [--skip-original] [--label NAME] [--out benchmarks/results/slam_logs.json]

Every raw CARMEN log ``*.clf*`` / ``*.log*`` with a ``*.relations`` file beside it is run as it is, and each
variant of :mod:`dyngrid.slam.variants` (written under ``--work``) is run too.  SLAM runs as a user would run
it, in a subprocess: ``dyngrid slam LOG --method graph --out T.tum --report R.json``; the trajectory is
scored with the relations metric (Kümmerle et al. 2009).  One JSON record per (log, variant, label):
translational relations error mean / std / median / max [m], the relations more than 0.5 m off, rotational
mean [deg], the consistency report's counts, any warning the run printed, and the wall time.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
FAR = 0.5  # [m] a relation this far off counts as failed


def find_logs(data: Path) -> dict:
    """``{stem: (log, relations)}`` for every raw log in ``data`` with a relations file beside it."""
    out = {}
    for rel in sorted(data.rglob("*.relations")):
        stem = rel.name[: -len(".relations")]
        for cand in sorted(rel.parent.iterdir()):
            name = cand.name
            if name.startswith(stem + ".") and not name.endswith(".relations") and (
                    ".clf" in name or ".log" in name) and "corrected" not in name:
                out[stem] = (cand, rel)
                break
    return out


def score(traj: Path, rel_path: Path) -> dict:
    from dyngrid.io.relations import read_relations
    from dyngrid.io.tum import read_tum
    from dyngrid.metrics.relations import relation_error, relation_errors

    t, poses = read_tum(traj)
    rel = read_relations(rel_path)
    err, ok = relation_errors(t, poses, rel)
    tr = np.hypot(err[:, 0], err[:, 1])
    summary = relation_error(t, poses, rel)
    return {"n_relations": len(rel), "n_matched": int(ok.sum()), "trans_mean": summary.trans_mean,
            "trans_std": summary.trans_std, "trans_median": float(np.median(tr)), "trans_max": summary.trans_max,
            "far": int((tr > FAR).sum()), "rot_mean": summary.rot_mean}


def run_one(log: Path, rel: Path, work: Path, tag: str, extra: list, env: dict, with_report: bool) -> dict:
    traj = work / f"{tag}.tum"
    report = work / f"{tag}.report.json"
    cmd = [sys.executable, "-m", "dyngrid", "slam", str(log), "--method", "graph", "--out", str(traj)]
    cmd += (["--report", str(report)] if with_report else []) + extra
    t0 = time.perf_counter()
    p = subprocess.run(cmd, capture_output=True, text=True, env=env)
    wall = time.perf_counter() - t0
    rec = {"command": " ".join(["dyngrid"] + cmd[3:]), "wall_s": wall, "exit": p.returncode,
           "warnings": [ln for ln in p.stderr.splitlines() if "warning" in ln.lower()]}
    if p.returncode != 0:
        rec["error"] = p.stderr.strip().splitlines()[-1] if p.stderr.strip() else ""
        return rec
    rec["relations"] = score(traj, rel)
    if report.exists():
        rep = json.loads(report.read_text())
        rec["report"] = {k: rep.get(k) for k in ("closures_accepted", "closures_switched_off", "hypotheses",
                                                 "scgp_rejected", "odometry", "laser")}
    return rec


def table(records, labels) -> str:
    """Markdown table: one row per (log, variant), the relations error of each label side by side."""
    rows = {}
    for r in records:
        rows.setdefault((r["log"], r["variant"]), {})[r["label"]] = r
    head = "| log | variant | " + " | ".join(
        f"{lab}: trans. mean ± std [m] | median | > {FAR} m | wall [s]" for lab in labels) + " |"
    sep = "|---|---|" + "---|---|---|---|" * len(labels)
    out = [head, sep]
    order = {"original": 0}
    for (log, var) in sorted(rows, key=lambda k: (k[0], order.get(k[1], 1), k[1])):
        cells = []
        for lab in labels:
            r = rows[(log, var)].get(lab)
            if r is None or "relations" not in r:
                cells += ["—"] * 4
                continue
            x = r["relations"]
            cells += [f"{x['trans_mean']:.4f} ± {x['trans_std']:.4f}", f"{x['trans_median']:.4f}",
                      f"{x['far']} of {x['n_matched']}", f"{r['wall_s']:.0f}"]
        out.append(f"| {log} | {var} | " + " | ".join(cells) + " |")
    return "\n".join(out)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--data", default="/work/shared/data", help="data directory (searched recursively)")
    ap.add_argument("--work", default=None, help="directory for the variant logs and trajectories (default: a "
                                                 "temporary directory)")
    ap.add_argument("--logs", default=None, help="comma-separated log stems (default: every log found)")
    ap.add_argument("--variants", default="all", help="all, none, or a comma-separated list")
    ap.add_argument("--skip-original", action="store_true", help="run only the variants, not the logs themselves")
    ap.add_argument("--seed", type=int, default=0, help="seed of the variants")
    ap.add_argument("--label", default="current", help="label of these runs in the JSON (e.g. the commit)")
    ap.add_argument("--out", default=str(ROOT / "benchmarks" / "results" / "slam_logs.json"))
    ap.add_argument("--code", default=None, help="run dyngrid from this source tree (PYTHONPATH of the runs), "
                                                 "e.g. an exported older commit")
    ap.add_argument("--table", default=None, metavar="LABELS",
                    help="print the markdown table of these comma-separated labels from --out and exit")
    ap.add_argument("--slam-args", default="", help="extra arguments for dyngrid slam (one string)")
    args = ap.parse_args(argv)
    if args.table:
        print(table(json.loads(Path(args.out).read_text()), args.table.split(",")))
        return 0

    from dyngrid.io.carmen import read_scanlog
    from dyngrid.io.relations import read_relations
    from dyngrid.slam.variants import VARIANTS, write_variant

    data = Path(args.data)
    if not data.is_dir():
        raise SystemExit(f"data directory not found: {data}")
    logs = find_logs(data)
    if args.logs:
        logs = {k: v for k, v in logs.items() if k in args.logs.split(",")}
    variants = (list(VARIANTS) if args.variants == "all" else
                [] if args.variants == "none" else args.variants.split(","))
    work = Path(args.work) if args.work else Path(tempfile.mkdtemp(prefix="slam_logs_"))
    work.mkdir(parents=True, exist_ok=True)
    out = Path(args.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    records = json.loads(out.read_text()) if out.exists() else []
    extra = args.slam_args.split()
    env = dict(os.environ)
    if args.code:
        env["PYTHONPATH"] = str(Path(args.code).resolve())
    helptext = subprocess.run([sys.executable, "-m", "dyngrid", "slam", "--help"], capture_output=True,
                              text=True, env=env).stdout
    with_report = "--report" in helptext
    for stem, (log_path, rel_path) in logs.items():
        jobs = [] if args.skip_original else [("original", log_path, rel_path)]
        if variants:
            log = read_scanlog(log_path)
            rel = read_relations(rel_path)
            for v in variants:
                lp, rp = write_variant(v, log, rel, work, stem, seed=args.seed)
                jobs.append((v, lp, rp))
        for variant, lp, rp in jobs:
            rec = {"log": stem, "variant": variant, "label": args.label, "seed": args.seed}
            rec.update(run_one(Path(lp), Path(rp), work, f"{stem}-{variant}-{args.label}", extra, env,
                               with_report))
            rec.update(machine={"cpus": os.cpu_count(), "platform": platform.platform(),
                                "load_avg_1min": os.getloadavg()[0]},
                       time=time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime()))
            records = [r for r in records if not (r["log"] == stem and r["variant"] == variant
                                                  and r["label"] == args.label)] + [rec]
            out.write_text(json.dumps(records, indent=1, default=float) + "\n")
            r = rec.get("relations")
            if r:
                print(f"{stem:8s} {variant:10s} {args.label:8s} trans {r['trans_mean']:.3f} ± {r['trans_std']:.3f} m "
                      f"median {r['trans_median']:.3f}, {r['far']} of {r['n_matched']} > {FAR} m, "
                      f"wall {rec['wall_s']:.0f} s", flush=True)
            else:
                print(f"{stem:8s} {variant:10s} {args.label:8s} failed: {rec.get('error')}", flush=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

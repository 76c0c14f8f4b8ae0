#!/bin/sh
# The committed full report: the simulated 12-session day, then every experiment at the counts
# the committed results use (10 global runs per session, 50 tracking and rejection runs, 15 experience runs,
# the memory table from those rows), then the report.
# Resumable: run it again after an interruption and it continues where it stopped.
#   DAY=/tmp/dyngrid-day OUT=experiments/results WORKERS=2 PY=python experiments/run_full.sh
# On a Dask cluster: SCHEDULER=tcp://host:8786 experiments/run_full.sh (day and OUT/cache on shared paths).
# The whole report of another RBPF-HMM option set, its MCL rows copied from the protocol's results instead of
# recomputed (the ablation table's rows: python experiments/ablation.py --run ROW):
#   OUT=/tmp/paper REUSE_FROM=experiments/results \
#   RBPF="--rbpf-weight bz --rbpf-dynamic flip --rbpf-prior stationary" experiments/run_full.sh
# (OUT/cache must then be a symbolic link to experiments/results/cache.)
set -eu
PY=${PY:-python}
DAY=${DAY:-/tmp/dyngrid-day}
OUT=${OUT:-experiments/results}
if [ -n "${SCHEDULER:-}" ]; then EXEC="--scheduler $SCHEDULER"; else EXEC="--workers ${WORKERS:-2}"; fi
OPTS="$EXEC --no-report ${RBPF:-}"
if [ -n "${REUSE_FROM:-}" ]; then OPTS="$OPTS --reuse-from $REUSE_FROM"; fi
[ -f "$DAY/manifest.json" ] || $PY -m dyngrid simulate parking-lot --out "$DAY" --seed 0
$PY -m dyngrid experiment tracking   --data "$DAY" --out "$OUT" --runs ${TRACKING_RUNS:-50} $OPTS
$PY -m dyngrid experiment rejection  --data "$DAY" --out "$OUT" --runs ${TRACKING_RUNS:-50} $OPTS
$PY -m dyngrid experiment experience --data "$DAY" --out "$OUT" --runs ${EXPERIENCE_RUNS:-15} \
    --methods experience,experience-gt,rbpf-hmm $OPTS
$PY -m dyngrid experiment global     --data "$DAY" --out "$OUT" --runs ${GLOBAL_RUNS:-10} $OPTS
$PY -m dyngrid experiment memory     --data "$DAY" --out "$OUT" --runs 1 $OPTS
$PY -m dyngrid experiment report --out "$OUT"

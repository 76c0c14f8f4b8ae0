#!/bin/sh
# The committed full report (issue 6): the simulated 12-session day, then every experiment at the counts
# the issue asks for (>= 10 global runs per session, >= 50 tracking runs), then the report.
# Resumable: run it again after an interruption and it continues where it stopped.
#   DAY=/tmp/dyngrid-day OUT=experiments/results WORKERS=2 PY=python experiments/run_full.sh
# On a Dask cluster: SCHEDULER=tcp://host:8786 experiments/run_full.sh (day and OUT/cache on shared paths).
set -eu
PY=${PY:-python}
DAY=${DAY:-/tmp/dyngrid-day}
OUT=${OUT:-experiments/results}
if [ -n "${SCHEDULER:-}" ]; then EXEC="--scheduler $SCHEDULER"; else EXEC="--workers ${WORKERS:-2}"; fi
[ -f "$DAY/manifest.json" ] || $PY -m dyngrid simulate parking-lot --out "$DAY" --seed 0
$PY -m dyngrid experiment tracking   --data "$DAY" --out "$OUT" --runs ${TRACKING_RUNS:-50} $EXEC --no-report
$PY -m dyngrid experiment rejection  --data "$DAY" --out "$OUT" --runs ${TRACKING_RUNS:-50} $EXEC --no-report
$PY -m dyngrid experiment experience --data "$DAY" --out "$OUT" --runs ${TRACKING_RUNS:-50} $EXEC --no-report
$PY -m dyngrid experiment memory     --data "$DAY" --out "$OUT" $EXEC --no-report
$PY -m dyngrid experiment global     --data "$DAY" --out "$OUT" --runs ${GLOBAL_RUNS:-10} $EXEC --no-report
$PY -m dyngrid experiment report --out "$OUT"

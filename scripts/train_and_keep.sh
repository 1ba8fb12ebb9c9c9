#!/usr/bin/env bash
# The studies' common tail: train the jobs of JOBS through the resumable queue (scripts/queue.sh,
# two runs at a time, one thread each; skipped with SKIP_TRAIN=1) but those already kept under
# OUT (on this machine or another: not trained again), pick and evaluate every run of
# SWEEP whose name matches GLOB (select_and_evaluate.sh's 100 validation / 500 test episodes; a run
# evaluated before is not evaluated again), and keep each evaluated run under OUT/<run name>.
#   bash scripts/train_and_keep.sh JOBS SWEEP OUT [GLOB]      (GLOB default: *_s*)
set -euo pipefail
cd "$(dirname "$0")/.."
PY=${PY:-.venv/bin/python}
jobs=$1; sweep=${2%/}; out=$3; glob=${4:-*_s*}
todo=$(mktemp)
trap 'rm -f "$todo"' EXIT
while read -r name args; do
  [ -f "$out/$name/evaluation_summary.json" ] || echo "$name $args"
done < "$jobs" > "$todo"
[ -n "${SKIP_TRAIN:-}" ] || PY=$PY bash scripts/queue.sh "$todo" "$sweep" 2
export PY REUSE_EVAL=1
# shellcheck disable=SC2086
{ ls -d "$sweep"/$glob/ 2>/dev/null || true; } | xargs -r -P 2 -I{} bash scripts/select_and_evaluate.sh {}
# shellcheck disable=SC2086
for run in "$sweep"/$glob/; do
  [ -f "$run/evaluation_final/summary.json" ] || continue
  PY=$PY bash scripts/keep_run.sh "$run" "$out/$(basename "$run")"
done

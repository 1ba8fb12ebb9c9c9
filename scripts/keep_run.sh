#!/usr/bin/env bash
# The small artifacts of one evaluated training run, into DST: config, metrics, selection,
# summaries, the test evaluation's curve and per-episode rows, and the selected policy as a
# slim checkpoint.
#   bash scripts/keep_run.sh RUN_DIR DST_DIR
set -euo pipefail
PY=${PY:-.venv/bin/python}
run=${1%/}; dst=$2
mkdir -p "$dst"
cp "$run/metrics.csv" "$run/config.yaml" "$run/selection.csv" "$dst/"
cp "$run/evaluation/summary.json" "$dst/evaluation_summary.json"
cp "$run/evaluation/coverage_curve.csv" "$dst/evaluation_coverage_curve.csv"
cp "$run/evaluation/episodes.csv" "$dst/evaluation_episodes.csv"
if [ -f "$run/summary.json" ]; then cp "$run/summary.json" "$dst/"; fi
if [ -f "$run/evaluation_final/summary.json" ]; then
  cp "$run/evaluation_final/summary.json" "$dst/evaluation_final_summary.json"
fi
$PY -c "import sys; from ergn_rl.policies.checkpoint import slim; slim(*sys.argv[1:])" \
  "$run/checkpoints/best.pt" "$dst/policy.pt"   # the selected weights: no optimizer, no target

#!/usr/bin/env bash
# Training under faults (docs/results.md, "Robustness to faults beyond the battery"): ERGN-LSTM
# under recipe=guide_margin_faults (recipe=guide_margin with every world drawing its breakdown
# rate in [0, 0.02] and its link-drop rate in [0, 0.5] at each reset), seeds 0-4, at the paper's
# scenario and scale, through the studies' queue (two runs at a time, one thread each; resumable)
# into SWEEP; each run picked on 100 validation episodes and measured on 500 test episodes of its
# own training conditions (select_and_evaluate.sh), kept under docs/results/guide_margin_faults/
# runs/; then the robustness grid and its section (scripts/robustness.sh), where these runs sit
# beside the battery-only ERGN-LSTM runs on the same conditions.
#   bash scripts/faults_training.sh [SWEEP_DIR]        (default multirun/best_recipe)
#   SEEDS=0,1 bash scripts/faults_training.sh          some seeds;  SKIP_TRAIN=1: keep what is trained
set -euo pipefail
cd "$(dirname "$0")/.."
PY=${PY:-.venv/bin/python}
SWEEP=${1:-multirun/best_recipe}
SEEDS=${SEEDS:-0,1,2,3,4}
OUT=docs/results/guide_margin_faults/runs
jobs=$(mktemp)
trap 'rm -f "$jobs"' EXIT
for s in ${SEEDS//,/ }; do   # a run kept before is not trained again (train_and_keep.sh)
  echo "q_ergn_lstm_guide_margin_faults_s$s algo=ergn_lstm recipe=guide_margin_faults seed=$s"
done > "$jobs"
PY=$PY bash scripts/train_and_keep.sh "$jobs" "$SWEEP" "$OUT" "q_ergn_lstm_guide_margin_faults_s*"
PY=$PY bash scripts/robustness.sh

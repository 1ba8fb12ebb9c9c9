#!/usr/bin/env bash
# The learning check of speed=fast (docs/benchmarks.md, "Speed switches"): ERGN-LSTM with
# recipe=guide_margin and speed=fast, seeds 0-2 at the paper's scale through the studies' queue
# (two runs at a time, one thread each: run again, it trains only what has not finished), each
# selected and evaluated under the protocol of the reference seeds (20 validation episodes, 100
# test episodes: those of docs/results/ablation/runs/q_ergn_lstm_guide_margin_s*), kept under
# docs/results/speed_check/runs/, and compared with scripts/learning_check.py.
#   bash scripts/speed_check.sh [SWEEP_DIR]          (default multirun/speed_check)
set -euo pipefail
cd "$(dirname "$0")/.."
PY=${PY:-.venv/bin/python}
SWEEP=${1:-multirun/speed_check}
SEEDS=${SEEDS:-0,1,2}
OUT=docs/results/speed_check
jobs=$(mktemp)
for s in ${SEEDS//,/ }; do
  echo "q_ergn_lstm_guide_margin_fast_s$s algo=ergn_lstm recipe=guide_margin speed=fast seed=$s loop.total_frames=800000"
done > "$jobs"
PY=$PY bash scripts/queue.sh "$jobs" "$SWEEP" 2
rm -f "$jobs"
export PY VAL_EPISODES=20 TEST_EPISODES=100 REUSE_EVAL=1
ls -d "$SWEEP"/*_s*/ | xargs -r -P 2 -I{} bash scripts/select_and_evaluate.sh {}
for run in "$SWEEP"/*_s*/; do
  PY=$PY bash scripts/keep_run.sh "$run" "$OUT/runs/$(basename "$run")"
done
$PY scripts/learning_check.py "docs/results/ablation/runs/q_ergn_lstm_guide_margin_s*" \
  "$OUT/runs/q_ergn_lstm_guide_margin_fast_s*" --out "$OUT/check.md" \
  --inject docs/benchmarks.md --name speed_check || true

#!/usr/bin/env bash
# The learning check of speed=fast (docs/benchmarks.md, "Speed switches"): seeds 0-2 of one
# method with speed=fast at the paper's scale through the studies' queue (two runs at a time,
# one thread each: run again, it trains only what has not finished), each selected and
# evaluated under the protocol of the reference seeds it is compared with, kept under
# docs/results/speed_check/runs/, and compared with scripts/learning_check.py.
#   CHECK=ergn_lstm (default): ERGN-LSTM, recipe=guide_margin (its DQN switches); reference
#     docs/results/ablation/runs/q_ergn_lstm_guide_margin_s* (20 validation, 100 test episodes)
#   CHECK=mappo: MAPPO, recipe=no_rescue_credit (its critic reading the state once); reference
#     docs/results/best_recipe/runs/q_mappo_no_rescue_credit_s* (100 validation, 500 test)
#   [CHECK=mappo] bash scripts/speed_check.sh [SWEEP_DIR]    (default multirun/speed_check)
set -euo pipefail
cd "$(dirname "$0")/.."
PY=${PY:-.venv/bin/python}
SWEEP=${1:-multirun/speed_check}
SEEDS=${SEEDS:-0,1,2}
CHECK=${CHECK:-ergn_lstm}
OUT=docs/results/speed_check
case $CHECK in
  ergn_lstm) algo=ergn_lstm recipe=guide_margin ref=docs/results/ablation/runs val=20 test=100
             markers=speed_check report=$OUT/check.md ;;
  mappo) algo=mappo recipe=no_rescue_credit ref=docs/results/best_recipe/runs val=100 test=500
         markers=speed_check_mappo report=$OUT/check_mappo.md ;;
  *) echo "CHECK=$CHECK; allowed: ergn_lstm | mappo" >&2; exit 2 ;;
esac
name=q_${algo}_${recipe}_fast
jobs=$(mktemp)
trap 'rm -f "$jobs"' EXIT
for s in ${SEEDS//,/ }; do
  echo "${name}_s$s algo=$algo recipe=$recipe speed=fast seed=$s loop.total_frames=800000"
done > "$jobs"
PY=$PY bash scripts/queue.sh "$jobs" "$SWEEP" 2
export PY VAL_EPISODES=$val TEST_EPISODES=$test REUSE_EVAL=1
ls -d "$SWEEP/${name}"_s*/ | xargs -r -P 2 -I{} bash scripts/select_and_evaluate.sh {}
for run in "$SWEEP/${name}"_s*/; do
  PY=$PY bash scripts/keep_run.sh "$run" "$OUT/runs/$(basename "$run")"
done
$PY scripts/learning_check.py "$ref/q_${algo}_${recipe}_s*" "$OUT/runs/${name}_s*" \
  --out "$report" --inject docs/benchmarks.md --name "$markers" || true

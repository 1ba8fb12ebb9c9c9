#!/usr/bin/env bash
# Every variant under recipe=guide_margin (issue "Which method should a swarm use?"): DQN, DGN
# and ERGN, seeds 0-4 at the paper's scale (ERGN-LSTM's five are the attribution study's),
# through the studies' queue (two runs at a time, one thread each; run again, it trains only what
# has not finished), each picked on 100 validation episodes and measured on 500 test episodes
# (select_and_evaluate.sh's defaults), kept under docs/results/best_recipe/runs/, then the
# ranking (scripts/ranking.sh).
#   bash scripts/best_recipe.sh [SWEEP_DIR]        (default multirun/best_recipe)
#   ALGOS=dgn SEEDS=5,6,7,8,9 bash scripts/best_recipe.sh     more seeds of one variant
set -euo pipefail
cd "$(dirname "$0")/.."
PY=${PY:-.venv/bin/python}
SWEEP=${1:-multirun/best_recipe}
ALGOS=${ALGOS:-ergn,dgn,dqn}
SEEDS=${SEEDS:-0,1,2,3,4}
OUT=docs/results/best_recipe/runs
jobs=$(mktemp)
for a in ${ALGOS//,/ }; do for s in ${SEEDS//,/ }; do
  echo "q_${a}_guide_margin_s$s algo=$a recipe=guide_margin seed=$s loop.total_frames=800000"
done; done > "$jobs"
PY=$PY bash scripts/train_and_keep.sh "$jobs" "$SWEEP" "$OUT"
rm -f "$jobs"
PY=$PY bash scripts/ranking.sh

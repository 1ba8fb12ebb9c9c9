#!/usr/bin/env bash
# Every method under one recipe (issue "Which method should a swarm use?"; default
# recipe=guide_margin): the paper's DQN, DGN, ERGN and ERGN-LSTM, QMIX, VDN, MAPPO and IPPO (MLP
# bodies) and MAPPO with the ERGN body (mappo_ergn: algo=mappo algo.body=ergn), seeds 0-4 at the
# paper's scale, through the studies' queue (two runs at a time, one thread each; run again, it
# trains only what has not finished), each picked on 100 validation episodes and measured on 500
# test episodes (select_and_evaluate.sh's defaults), kept under docs/results/best_recipe/runs/,
# then the table of every kept run (docs/results.md, "Every method under one recipe") and
# the ranking (scripts/ranking.sh).
#   bash scripts/best_recipe.sh [SWEEP_DIR]        (default multirun/best_recipe)
#   ALGOS=dgn SEEDS=5,6,7,8,9 bash scripts/best_recipe.sh     more seeds of one method
#   ALGOS=mappo,ippo RECIPE=no_rescue_credit bash scripts/best_recipe.sh   another recipe
#   ALGOS=ergn RECIPE=guide_margin_long bash scripts/best_recipe.sh       the 885-cell attempt
set -euo pipefail
cd "$(dirname "$0")/.."
PY=${PY:-.venv/bin/python}
SWEEP=${1:-multirun/best_recipe}
ALGOS=${ALGOS:-dqn,dgn,ergn,ergn_lstm,qmix,vdn,mappo,ippo,mappo_ergn}
SEEDS=${SEEDS:-0,1,2,3,4}
RECIPE=${RECIPE:-guide_margin}
FRAMES=${FRAMES:-}            # world-steps (default: the recipe's, 800,000 but for *_long)
OUT=docs/results/best_recipe/runs
jobs=$(mktemp)
for a in ${ALGOS//,/ }; do
  case $a in   # METHOD_BODY: a method over another network body (algo.body)
    mappo_*|ippo_*|qmix_*|vdn_*) algo="algo=${a%%_*} algo.body=${a#*_}" ;;
    *) algo="algo=$a" ;;
  esac
  for s in ${SEEDS//,/ }; do
    echo "q_${a}_${RECIPE}_s$s $algo recipe=$RECIPE seed=$s${FRAMES:+ loop.total_frames=$FRAMES}"
  done
done > "$jobs"
PY=$PY bash scripts/train_and_keep.sh "$jobs" "$SWEEP" "$OUT"
rm -f "$jobs"
# the table of every kept run (train minutes beside cells; single seeds too), then the ranking
$PY -m ergn_rl.report "$OUT" --out docs/results/best_recipe --inject docs/results.md --name methods
PY=$PY bash scripts/ranking.sh

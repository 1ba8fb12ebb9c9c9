#!/usr/bin/env bash
# The main table of the README and docs/results.md: every method under the default recipe
# (recipe=guide_margin) at the paper's scenario and scale (L = 30, N = 10, 800,000 world-steps),
# seeds 0-4: the paper's DQN, DGN, ERGN and ERGN-LSTM, QMIX and VDN (MLP bodies), MAPPO and IPPO
# (MLP actors) and MAPPO with the ERGN body (mappo_ergn), beside the scripted baselines and the
# generalisation of each family's best run (N = 5, N = 20, L = 40).
#  1. training through the studies' queue (two runs at a time, one thread each; run again, it
#     trains only what has not finished and resumes what was interrupted; a run already kept
#     under docs/results/best_recipe/runs/ is not trained again: train_and_keep.sh) into SWEEP;
#  2. each run picked on 100 validation episodes and measured on 500 test episodes
#     (select_and_evaluate.sh's defaults), kept under docs/results/best_recipe/runs/;
#  3. the scripted baselines on the same 500 test episodes;
#  4. per family (DQN variants; QMIX / VDN; PPO), the kept run with the best validation score,
#     evaluated without retraining at N = 5, N = 20 and L = 40 (scripts/generalise.sh);
#  5. the table of every kept run (train minutes beside cells; rows of another recipe too, e.g.
#     PPO under no_rescue_credit) into the README and docs/results.md, every method against DGN
#     under guide_margin (Welch differences), then the ranking.
#   bash scripts/paper_results.sh [SWEEP_DIR]                     (default multirun/best_recipe)
#   ALGOS=dgn,ergn SEEDS=5,6,7,8,9 bash scripts/paper_results.sh   more seeds of some methods
#   ALGOS=mappo,ippo RECIPE=no_rescue_credit bash scripts/paper_results.sh   another recipe
#   ALGOS=ergn RECIPE=guide_margin_long bash scripts/paper_results.sh        the 885-cell attempt
#   ALGOS=mappo RECIPE=no_rescue_credit_long SPEED=fast bash scripts/paper_results.sh
#                                 MAPPO's long budget with its critic switch (2.6x; benchmarks.md)
#   SKIP_TRAIN=1 bash scripts/paper_results.sh      evaluate, keep and report what is trained
# The base recipe's table (the former default) is scripts/base_results.sh.
set -euo pipefail
cd "$(dirname "$0")/.."
PY=${PY:-.venv/bin/python}
SWEEP=${1:-multirun/best_recipe}
ALGOS=${ALGOS:-dqn,dgn,ergn,ergn_lstm,qmix,vdn,mappo,ippo,mappo_ergn}
SEEDS=${SEEDS:-0,1,2,3,4}
RECIPE=${RECIPE:-guide_margin}
FRAMES=${FRAMES:-}            # world-steps (default: the recipe's, 800,000 but for *_long)
SPEED=${SPEED:-}              # speed=SPEED for the runs trained (default: exact, bit for bit)
TEST_EPISODES=${TEST_EPISODES:-500}
case $SPEED in ""|exact|fast) ;; *) echo "SPEED=$SPEED; allowed: exact | fast" >&2; exit 2 ;; esac
DOC=docs/results/best_recipe
OUT=$DOC/runs

# 1-2. train, pick, evaluate and keep
jobs=$(mktemp)
trap 'rm -f "$jobs"' EXIT
for a in ${ALGOS//,/ }; do
  case $a in   # METHOD_BODY: a method over another network body (algo.body)
    mappo_*|ippo_*|qmix_*|vdn_*) algo="algo=${a%%_*} algo.body=${a#*_}" ;;
    *) algo="algo=$a" ;;
  esac
  for s in ${SEEDS//,/ }; do
    echo "q_${a}_${RECIPE}_s$s $algo recipe=$RECIPE seed=$s${FRAMES:+ loop.total_frames=$FRAMES}${SPEED:+ speed=$SPEED}"
  done
done > "$jobs"
# (only this recipe's runs: another study sharing SWEEP keeps its own)
PY=$PY TEST_EPISODES=$TEST_EPISODES bash scripts/train_and_keep.sh "$jobs" "$SWEEP" "$OUT" \
  "q_*_${RECIPE}_s*"

# 3. the scripted baselines on the same test episodes (seed 12345)
for algo in random local_frontier frontier; do
  dst=$DOC/evaluations/$algo run=$SWEEP/baselines/$algo
  [ -f "$dst/summary.json" ] && continue
  $PY -m ergn_rl.evaluate algo=$algo episodes="$TEST_EPISODES" gif=false out_dir="$run" \
    hydra.run.dir="$run"
  mkdir -p "$dst" && cp "$run/summary.json" "$run/coverage_curve.csv" "$run/healthy_curve.csv" "$dst/"
done

# 4. generalisation of each family's best run by its validation score, no retraining (skipped
#    where its three rows are kept already)
for family in "dqn dgn ergn ergn_lstm" "qmix vdn" "mappo ippo mappo_ergn"; do
  globs=()
  for a in $family; do globs+=("$OUT/q_${a}_*_s*/selection.csv"); done
  best=$($PY scripts/best_run.py "${globs[@]}" 2>/dev/null) || continue   # none kept yet
  name=$(basename "$best")
  # kept before (the same policy on the same episodes): nothing to evaluate
  ls "$DOC/evaluations/$name"@{uavs5,uavs20,size40}/summary.json > /dev/null 2>&1 && continue
  for a in $family; do   # a former best of this family: its rows go
    for g in "$DOC/evaluations/q_${a}_"*@*; do
      case ${g##*/} in "$name"@*) ;; *) rm -rf "$g" ;; esac
    done
  done
  EPISODES=$TEST_EPISODES REUSE_EVAL=1 PY=$PY bash scripts/generalise.sh "$best/policy.pt" \
    "$SWEEP/generalisation/$name" "$name"
  for g in "$SWEEP/generalisation/$name"/*/; do
    dst=$DOC/evaluations/$name@$(basename "$g"); mkdir -p "$dst"
    cp "$g/summary.json" "$g/coverage_curve.csv" "$g/healthy_curve.csv" "$dst/"
  done
done

# 5. the main table (README, docs/results.md), every method against DGN under the default recipe
#    (Welch intervals over seeds: the rescue mask is ERGN's row), and the ranking
$PY -m ergn_rl.report "$OUT" "$DOC/evaluations" --out "$DOC" --inject docs/results.md \
  --inject README.md
$PY -m ergn_rl.report "$OUT" --against algo=dgn --only guide_margin --name against_dgn \
  --out "$DOC" --inject docs/results.md
PY=$PY bash scripts/ranking.sh

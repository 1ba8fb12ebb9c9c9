#!/usr/bin/env bash
# The attribution study of docs/results.md: each recipe x variant x seed at the paper's scale
# (800,000 world-steps), two runs at a time with one thread each (scripts/queue.sh: run again,
# it trains only the runs that have not finished), into their own sweep folder
# (not docs/results/runs/, which holds the base table's runs only); then selection and
# evaluation as for the base table, each run's small artifacts under docs/results/STUDY/runs
# (STUDY: the folder's name), and the comparison table, injected into docs/results.md.
#   bash scripts/ablation.sh [SWEEP_DIR]              the attribution table (multirun/ablation)
#   bash scripts/paper_information.sh                 the paper-information study (same steps)
#   TRAIN_ONLY=1 / SKIP_TRAIN=1 / REUSE_EVAL=1        as in base_results.sh
# The recipe=base rows come from the base table's runs (scripts/base_results.sh), the
# recipe=paper and recipe=paper_obs rows from the paper-information study.
set -euo pipefail
cd "$(dirname "$0")/.."
PY=${PY:-.venv/bin/python}
SWEEP=${1:-multirun/ablation}
STUDY=$(basename "$SWEEP")
FRAMES=${FRAMES:-800000}
# the study: these variants and removals (guide_margin, an addition, is trained for ERGN-LSTM
# with 5 seeds: RECIPES=guide_margin ALGOS=ergn_lstm SEEDS=0,1,2,3,4)
STUDY_ALGOS=ergn_lstm,dgn
STUDY_RECIPES=no_guide,no_rescuer_bonus,no_stranded_bonus,no_rescue_credit,no_team_reward,one_step,no_beacons,no_sensors,no_near_offsets
ALGOS=${ALGOS:-$STUDY_ALGOS}
SEEDS=${SEEDS:-0,1,2}
RECIPES=${RECIPES:-$STUDY_RECIPES}
ARGS=${ARGS:-}
# the table: every kept run under these folders against the same variant's recipe=base
# (the whole study, whichever part this invocation trained)
AGAINST=${AGAINST:-recipe=base}
ONLY=${ONLY:-$STUDY_ALGOS}
ORDER=${ORDER:-base,guide_margin,$STUDY_RECIPES,paper_obs,paper}
REPORT_DIRS=${REPORT_DIRS:-docs/results/runs docs/results/$STUDY/runs docs/results/paper_information/runs}

if [ -z "${SKIP_TRAIN:-}" ]; then   # one job per run, recipe by recipe: SWEEP/q_ALGO_RECIPE_sSEED
  jobs=$(mktemp)
  for r in ${RECIPES//,/ }; do for s in ${SEEDS//,/ }; do for a in ${ALGOS//,/ }; do
    echo "q_${a}_${r}_s${s} algo=$a recipe=$r seed=$s loop.total_frames=$FRAMES $ARGS"
  done; done; done > "$jobs"
  PY=$PY bash scripts/queue.sh "$jobs" "$SWEEP" 2
  rm -f "$jobs"
fi
[ -n "${TRAIN_ONLY:-}" ] && exit 0
# the protocol of the committed tables (select_and_evaluate.sh's defaults are 100 / 500)
export PY REUSE_EVAL VAL_EPISODES=${VAL_EPISODES:-20} TEST_EPISODES=${TEST_EPISODES:-100}
{ ls -d "$SWEEP"/*_s*/ 2>/dev/null || true; } | xargs -r -P 2 -I{} bash scripts/select_and_evaluate.sh {}
for run in "$SWEEP"/*_s*/; do
  [ -f "$run/evaluation/summary.json" ] || continue
  PY=$PY bash scripts/keep_run.sh "$run" "docs/results/$STUDY/runs/$(basename "$run")"
done
existing=$(for d in $REPORT_DIRS; do [ -d "$d" ] && echo "$d"; done)
# shellcheck disable=SC2086
$PY -m ergn_rl.report $existing --against "$AGAINST" --only "$ONLY" --order "$ORDER" \
  --name "$STUDY" --out "docs/results/$STUDY" --inject docs/results.md

#!/usr/bin/env bash
# The attribution study of docs/results.md: each recipe x variant x seed at the paper's scale
# (800,000 world-steps), two runs at a time with one thread each, into their own sweep folder
# (not docs/results/runs/, which holds the main table's runs only); then selection and
# evaluation as for the main table, and the report.
#   bash scripts/ablation.sh [SWEEP_DIR]                                   the attribution table
#   RECIPES=paper_obs,paper ALGOS=dgn,ergn,ergn_lstm SEEDS=0,1,2,3,4 \
#     bash scripts/ablation.sh multirun/paper_information                   the paper-information study
#   TRAIN_ONLY=1 / SKIP_TRAIN=1 / REUSE_EVAL=1                             as in paper_results.sh
# The recipe=default rows come from the main table's runs (scripts/paper_results.sh).
set -euo pipefail
cd "$(dirname "$0")/.."
PY=${PY:-.venv/bin/python}
SWEEP=${1:-multirun/ablation}
FRAMES=${FRAMES:-800000}
ALGOS=${ALGOS:-ergn_lstm,dgn}
SEEDS=${SEEDS:-0,1,2}
RECIPES=${RECIPES:-paper,no_guide,no_rescuer_bonus,no_stranded_bonus,no_rescue_credit,no_team_reward,one_step,no_beacons,no_sensors,no_near_offsets,paper_obs}
ARGS=${ARGS:-}

if [ -z "${SKIP_TRAIN:-}" ]; then
  $PY -m ergn_rl.train -m hydra/launcher=local hydra.launcher.n_jobs=2 threads=1 \
    recipe="$RECIPES" seed="$SEEDS" algo="$ALGOS" loop.total_frames="$FRAMES" eval.episodes=0 \
    loop.progress=lines hydra.sweep.dir="$SWEEP" $ARGS
fi
[ -n "${TRAIN_ONLY:-}" ] && exit 0
export PY REUSE_EVAL
ls -d "$SWEEP"/*_s*/ | xargs -P 2 -I{} bash scripts/select_and_evaluate.sh {}
$PY -m ergn_rl.report "$SWEEP" --out "$SWEEP/report"
# each evaluated run's small artifacts under docs/results/STUDY/runs (STUDY: the folder's name)
for run in "$SWEEP"/*_s*/; do
  [ -f "$run/evaluation/summary.json" ] || continue
  PY=$PY bash scripts/keep_run.sh "$run" "docs/results/$(basename "$SWEEP")/runs/$(basename "$run")"
done

#!/usr/bin/env bash
# Can the paper's own method reach the paper's numbers? (issue 25; docs/results.md, section
# between the paper_ceiling markers). Every step is resumable; run again, it does only what is
# missing:
#  1. the search: python -m ergn_rl.search space=paper_open (30 trials of ERGN-LSTM under
#     recipe=paper at 800k world-steps, two at a time; a rerun runs the remainder and resumes
#     unfinished trials) into SWEEP (default multirun/search/paper_open); SKIP_SEARCH=1 only
#     rewrites its tables and plots. The study is copied to OUT/optuna.db after every trial
#     (keep_copy, committed with the results), and a SWEEP without its optuna.db starts from
#     that copy, so the search goes on from another machine or a fresh clone;
#  2. the best trial's choices (SWEEP/best.yaml), which conf/recipe/paper_tuned.yaml must hold
#     (written by hand from best.yaml; until it exists the script stops after step 1 and 4);
#  3. the confirmation: DQN, DGN, ERGN and ERGN-LSTM under recipe=paper_tuned, seeds 0-4 (the
#     search's trials train with seeds 1000+), through the studies' queue into CONFIRM (default
#     multirun/paper_ceiling), each picked on 100 validation episodes and measured on 500 test
#     episodes (select_and_evaluate.sh) and kept under docs/results/paper_ceiling/runs/
#     (keep_run.sh), as scripts/paper_results.sh does; SKIP_TRAIN=1 evaluates what is trained;
#  4. the section: trial table, best choices, importance, cost and the 4 x 5 confirmation beside
#     the paper's ~300/500/550/600 cells -> docs/results/paper_ceiling/section.md, injected into
#     docs/results.md when it has the markers.
#   bash scripts/paper_ceiling.sh [SWEEP] [CONFIRM]     (OUT, DOC: where the kept files and the
#   section go; ALGOS, SEEDS, N_TRIALS as in scripts/paper_results.sh)
set -euo pipefail
cd "$(dirname "$0")/.."
PY=${PY:-.venv/bin/python}
SWEEP=${1:-multirun/search/paper_open}
CONFIRM=${2:-multirun/paper_ceiling}
ALGOS=${ALGOS:-dqn,dgn,ergn,ergn_lstm}
SEEDS=${SEEDS:-0,1,2,3,4}
OUT=${OUT:-docs/results/paper_ceiling}
DOC=${DOC:-docs/results.md}
mkdir -p "$OUT"

if [ -z "${SKIP_SEARCH:-}" ]; then
  $PY -m ergn_rl.search space=paper_open n_trials="${N_TRIALS:-30}" hydra.run.dir="$SWEEP" \
    keep_copy="$OUT/optuna.db"
elif [ -f "$SWEEP/optuna.db" ] || [ -f "$OUT/optuna.db" ]; then
  $PY -m ergn_rl.search space=paper_open report_only=true hydra.run.dir="$SWEEP" \
    keep_copy="$OUT/optuna.db"
fi
for f in trials.csv best.yaml importance.csv slice.png importance.png; do
  if [ -f "$SWEEP/$f" ]; then cp "$SWEEP/$f" "$OUT/"; fi
done
if [ -f "$SWEEP/best.yaml" ]; then
  echo "best trial:"; sed -n '/^overrides:/,/^params:/{/^params:/!p}' "$SWEEP/best.yaml"
fi

if [ -f conf/recipe/paper_tuned.yaml ]; then
  jobs=$(mktemp)
  for a in ${ALGOS//,/ }; do for s in ${SEEDS//,/ }; do
    echo "c_${a}_paper_tuned_s$s algo=$a recipe=paper_tuned seed=$s loop.total_frames=800000"
  done; done > "$jobs"
  PY=$PY bash scripts/train_and_keep.sh "$jobs" "$CONFIRM" "$OUT/runs" "c_*_s*"
  rm -f "$jobs"
else
  echo "no conf/recipe/paper_tuned.yaml yet: write it from $SWEEP/best.yaml, then run again" \
       "for the confirmation"
fi

$PY scripts/paper_ceiling_section.py "$SWEEP" "$OUT/runs" "$OUT/section.md" "$DOC"

#!/usr/bin/env bash
# The paper's claim under the paper's information (docs/results.md): DGN and ERGN with the
# paper's observation and today's training (recipe=paper_obs), 10 seeds each (the comparison
# the section's conclusion rests on), ERGN-LSTM with it, 5 seeds, and the three with the paper's
# whole method (recipe=paper), 3 seeds. The table sets each recipe's ERGN and ERGN-LSTM beside
# its DGN, and the base table's recipe=base runs beside theirs.
#   bash scripts/paper_information.sh          (TRAIN_ONLY / SKIP_TRAIN / REUSE_EVAL as in ablation.sh)
set -euo pipefail
cd "$(dirname "$0")/.."
SWEEP=multirun/paper_information
if [ -z "${SKIP_TRAIN:-}" ]; then
  RECIPES=paper_obs ALGOS=dgn,ergn SEEDS=0,1,2,3,4,5,6,7,8,9 TRAIN_ONLY=1 bash scripts/ablation.sh $SWEEP
  RECIPES=paper_obs ALGOS=ergn_lstm SEEDS=0,1,2,3,4 TRAIN_ONLY=1 bash scripts/ablation.sh $SWEEP
  RECIPES=paper ALGOS=dgn,ergn,ergn_lstm SEEDS=0,1,2 TRAIN_ONLY=1 bash scripts/ablation.sh $SWEEP
fi
[ -n "${TRAIN_ONLY:-}" ] && exit 0
SKIP_TRAIN=1 AGAINST=algo=dgn ONLY=base,paper_obs,paper ORDER=base,paper_obs,paper \
  REPORT_DIRS="docs/results/runs docs/results/paper_information/runs" \
  bash scripts/ablation.sh $SWEEP

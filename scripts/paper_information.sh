#!/usr/bin/env bash
# The paper's claim under the paper's information (docs/results.md): DGN, ERGN and ERGN-LSTM,
# 5 seeds each, with the paper's observation and today's training (recipe=paper_obs) and with
# the paper's whole method (recipe=paper); the table sets each recipe's ERGN and ERGN-LSTM
# beside its DGN, and the main table's recipe=default runs beside theirs.
#   bash scripts/paper_information.sh          (TRAIN_ONLY / SKIP_TRAIN / REUSE_EVAL as in ablation.sh)
set -euo pipefail
cd "$(dirname "$0")/.."
RECIPES=${RECIPES:-paper_obs,paper} ALGOS=${ALGOS:-dgn,ergn,ergn_lstm} SEEDS=${SEEDS:-0,1,2,3,4} \
  AGAINST=algo=dgn ONLY=default,paper_obs,paper ORDER=default,paper_obs,paper \
  REPORT_DIRS="docs/results/runs docs/results/paper_information/runs" \
  bash scripts/ablation.sh multirun/paper_information

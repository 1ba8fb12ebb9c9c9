#!/usr/bin/env bash
# ERGN-LSTM past 800 cells (docs/results.md, "Learning from the guide's actions"):
# recipe=guide_margin, 5 seeds at the paper's scale through the attribution study's queue and
# protocol (which also writes its row of the attribution table), then the best seed's
# generalisation (scripts/generalise.sh), and a main-table-style report beside recipe=base's
# ERGN-LSTM seeds and the scripted baselines, injected into docs/results.md.
#   bash scripts/guide_margin.sh            (TRAIN_ONLY / SKIP_TRAIN / REUSE_EVAL as in ablation.sh)
set -euo pipefail
cd "$(dirname "$0")/.."
PY=${PY:-.venv/bin/python}
SWEEP=multirun/ablation
OUT=docs/results/guide_margin
RECIPES=guide_margin ALGOS=ergn_lstm SEEDS=0,1,2,3,4 PY=$PY bash scripts/ablation.sh $SWEEP
[ -n "${TRAIN_ONLY:-}" ] && exit 0
best=$($PY scripts/best_run.py "docs/results/ablation/runs/*_ergn_lstm_guide_margin_s*/evaluation_summary.json")
echo "best guide_margin run: $best"
PY=$PY bash scripts/generalise.sh "$best/policy.pt" multirun/guide_margin/generalisation ergn_lstm_guide_margin
for g in multirun/guide_margin/generalisation/*; do
  dst=$OUT/generalisation/$(basename "$g"); mkdir -p "$dst"
  cp "$g/summary.json" "$g/coverage_curve.csv" "$g/healthy_curve.csv" "$dst/"
done
$PY -m ergn_rl.report docs/results/runs/*_ergn_lstm_default_s* \
  docs/results/ablation/runs/*_ergn_lstm_guide_margin_s* "$OUT/generalisation" \
  docs/results/evaluations/local_frontier docs/results/evaluations/frontier \
  --name guide_margin --out "$OUT" --inject docs/results.md

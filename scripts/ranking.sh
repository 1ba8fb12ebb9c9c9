#!/usr/bin/env bash
# The ranking that opens docs/results.md: every method with two or more kept, evaluated runs,
# ranked by the interquartile mean of its cells at the last step over seeds, with rliable's
# stratified-bootstrap 95 % intervals and the probability of improvement between every pair;
# the scripted baselines as reference lines; and all evaluations in marl-eval's JSON layout
# (docs/results/ranking/marl_eval.json).      bash scripts/ranking.sh
# Each method's runs come from the study that trained them (each run under its own protocol:
# docs/results.md, "Setup"); the test-time-noise rows are scripts/test_noise.sh's evaluations of
# the best_recipe policies, the scripted baselines those of the main table (500 test episodes);
# DIRS overrides the list.
set -euo pipefail
cd "$(dirname "$0")/.."
PY=${PY:-.venv/bin/python}
shopt -s nullglob
default_dirs=(docs/results/runs docs/results/ablation/runs/q_ergn_lstm_guide_margin_s*
              docs/results/best_recipe/runs docs/results/test_noise/runs
              docs/results/best_recipe/evaluations)
# shellcheck disable=SC2206
dirs=(${DIRS:-${default_dirs[@]}})
existing=()
for d in "${dirs[@]}"; do [ -d "$d" ] && existing+=("$d"); done   # a study not yet kept: skipped
$PY -m ergn_rl.report "${existing[@]}" --ranking --out docs/results/ranking --inject docs/results.md

#!/usr/bin/env bash
# Robustness maps (docs/results.md, "Robustness to faults beyond the battery"): every kept policy
# of the main table (docs/results/runs/*/policy.pt), the ERGN-LSTM recipe=guide_margin seeds and
# the three scripted baselines, on the grid fault_rate {0, 0.005, 0.01, 0.02} x link_drop
# {0, 0.25, 0.5} x loss_prob {0, 0.5} (24 conditions), 100 test episodes each (seed 12345), then
# the tables and figures (python -m ergn_rl.evaluation.robustness), injected into docs/results.md.
#   bash scripts/robustness.sh
# Resumable: an evaluation whose summary.json exists is skipped (only summary.json is kept, under
# OUT/evals/METHOD/RUN/CONDITION/). Two evaluations at a time, one thread each. Overrides:
#   POLICIES="glob ..."   the learned policies (default: the two sets above; "" for none; add
#                         the recipe=guide_margin_faults runs here once they are kept)
#   SCRIPTED="random local_frontier frontier"   the scripted baselines ("" for none)
#   FAULT_RATES="0 0.005 0.01 0.02" LINK_DROPS="0 0.25 0.5" LOSS_PROBS="0 0.5"   the grid
#   EPISODES=100 SEED=12345   test episodes and evaluation seed;  JOBS=2   parallel evaluations
#   EXTRA="env=small"     more ergn_rl.evaluate overrides for every evaluation (a scripted
#                         baseline's scenario; a checkpoint keeps its own but for env.* fields)
#   OUT=docs/results/robustness   INJECT=docs/results.md ("" : write the report only)
#   SKIP_EVAL=1           only the report, from the evaluations already there
set -euo pipefail
cd "$(dirname "$0")/.."
PY=${PY:-.venv/bin/python}
shopt -s nullglob
default_policies="docs/results/runs/*/policy.pt docs/results/ablation/runs/q_ergn_lstm_guide_margin_s*/policy.pt"
# shellcheck disable=SC2206
policies=(${POLICIES-$default_policies})
SCRIPTED=${SCRIPTED-random local_frontier frontier}
OUT=${OUT:-docs/results/robustness}
INJECT=${INJECT-docs/results.md}
export PY EPISODES=${EPISODES:-100} SEED=${SEED:-12345} EXTRA=${EXTRA:-}

# one evaluation: LINE = OUT_DIR then ergn_rl.evaluate arguments; written to a scratch folder
# and only its summary.json kept, so a folder with a summary.json is a finished evaluation
evaluate_one() {
  local dst=$1; shift
  [ -f "$dst/summary.json" ] && return 0
  local tmp; tmp=$(mktemp -d)
  # shellcheck disable=SC2086
  OMP_NUM_THREADS=1 $PY -m ergn_rl.evaluate "$@" episodes="$EPISODES" seed="$SEED" gif=false \
    out_dir="$tmp" hydra.run.dir="$tmp" $EXTRA > "$tmp/stdout.txt" 2>&1 \
    || { cat "$tmp/stdout.txt" >&2; rm -rf "$tmp"; return 1; }
  mkdir -p "$dst" && cp "$tmp/summary.json" "$dst/summary.json" && rm -rf "$tmp"
  echo "done $dst"
}
export -f evaluate_one

if [ -z "${SKIP_EVAL:-}" ]; then
  args=()
  for p in "${policies[@]}"; do args+=(--policy "$p"); done
  $PY -m ergn_rl.evaluation.robustness "$OUT" --plan "${args[@]}" --scripted "$SCRIPTED" \
    --fault-rates "${FAULT_RATES:-0 0.005 0.01 0.02}" --link-drops "${LINK_DROPS:-0 0.25 0.5}" \
    --loss-probs "${LOSS_PROBS:-0 0.5}" > "${TMPDIR:-/tmp}/robustness_plan.$$"
  echo "$(wc -l < "${TMPDIR:-/tmp}/robustness_plan.$$") evaluations to run"
  xargs -r -P "${JOBS:-2}" -L 1 bash -c 'evaluate_one "$@"' _ < "${TMPDIR:-/tmp}/robustness_plan.$$"
  rm -f "${TMPDIR:-/tmp}/robustness_plan.$$"
fi
inject=()
[ -n "$INJECT" ] && inject=(--inject "$INJECT")
$PY -m ergn_rl.evaluation.robustness "$OUT" --out "$OUT" "${inject[@]}"

#!/usr/bin/env bash
# Robustness maps (docs/results.md, "Robustness to faults beyond the battery"): seeds 0-4 of every
# method of the main table (recipe=guide_margin: docs/results/best_recipe/runs/, ERGN-LSTM's seeds
# from docs/results/ablation/runs/), of the recipe=guide_margin_faults runs, and the three scripted
# baselines, on the grid fault_rate {0, 0.005, 0.01, 0.02} x link_drop
# {0, 0.25, 0.5} x loss_prob {0, 0.5} (24 conditions), 100 test episodes each (seed 12345), then
# the tables and figures (python -m ergn_rl.evaluation.robustness), injected into docs/results.md.
#   bash scripts/robustness.sh
# Resumable: an evaluation whose summary.json exists is skipped (only summary.json is kept, under
# OUT/evals/METHOD/RUN/CONDITION/). Two processes, one thread each, share the evaluations, each
# running its share in turn (ergn_rl.evaluation.command: one start-up per share). Overrides:
#   POLICIES="glob ..."   the learned policies (default: the sets above; "" for none)
#   SCRIPTED="random local_frontier frontier"   the scripted baselines ("" for none)
#   FAULT_RATES="0 0.005 0.01 0.02" LINK_DROPS="0 0.25 0.5" LOSS_PROBS="0 0.5"   the grid
#   EPISODES=100 SEED=12345   test episodes and evaluation seed;  JOBS=2   parallel processes
#   EXTRA="env=small"     more ergn_rl.evaluate overrides for every evaluation (a scripted
#                         baseline's scenario; a checkpoint keeps its own but for env.* fields)
#   OUT=docs/results/robustness   INJECT=docs/results.md ("" : write the report only)
#   SKIP_EVAL=1           only the report, from the evaluations already there
set -euo pipefail
cd "$(dirname "$0")/.."
PY=${PY:-.venv/bin/python}
shopt -s nullglob
main=docs/results/best_recipe/runs
faults=docs/results/guide_margin_faults/runs   # scripts/faults_training.sh
default_policies="docs/results/ablation/runs/q_ergn_lstm_guide_margin_s[0-4]/policy.pt"
for m in dqn dgn ergn qmix vdn ippo mappo mappo_ergn; do
  default_policies="$default_policies $main/q_${m}_guide_margin_s[0-4]/policy.pt"
done
default_policies="$default_policies $faults/q_ergn_lstm_guide_margin_faults_s[0-4]/policy.pt"
# shellcheck disable=SC2206
policies=(${POLICIES-$default_policies})
SCRIPTED=${SCRIPTED-random local_frontier frontier}
OUT=${OUT:-docs/results/robustness}
INJECT=${INJECT-docs/results.md}
export PY EPISODES=${EPISODES:-100} SEED=${SEED:-12345} EXTRA=${EXTRA:-}

if [ -z "${SKIP_EVAL:-}" ]; then
  args=()
  for p in "${policies[@]}"; do args+=(--policy "$p"); done
  work=$(mktemp -d)
  trap 'rm -rf "$work"' EXIT
  $PY -m ergn_rl.evaluation.robustness "$OUT" --plan "${args[@]}" --scripted "$SCRIPTED" \
    --fault-rates "${FAULT_RATES:-0 0.005 0.01 0.02}" --link-drops "${LINK_DROPS:-0 0.25 0.5}" \
    --loss-probs "${LOSS_PROBS:-0 0.5}" \
    | sed "s|\$| episodes=$EPISODES seed=$SEED gif=false $EXTRA|" > "$work/plan"
  echo "$(wc -l < "$work/plan") evaluations to run"
  # JOBS processes, one thread each, each evaluating its share of the plan in turn (one Python
  # start-up per share instead of one per evaluation; a finished one keeps its summary.json)
  jobs=${JOBS:-2}; pids=()
  for k in $(seq 0 $((jobs - 1))); do
    awk -v k="$k" -v n="$jobs" 'NR % n == k' "$work/plan" > "$work/share$k"
    [ -s "$work/share$k" ] || continue
    OMP_NUM_THREADS=1 $PY -m ergn_rl.evaluation.command "$work/share$k" &
    pids+=($!)
  done
  for pid in "${pids[@]}"; do wait "$pid"; done
fi
inject=()
[ -n "$INJECT" ] && inject=(--inject "$INJECT")
$PY -m ergn_rl.evaluation.robustness "$OUT" --out "$OUT" "${inject[@]}"

#!/usr/bin/env bash
# Decentralised action noise at test time (each UAV replaces its greedy action by a uniform
# random one with probability eps, its own coin; ergn_rl/policies/noise.py), on every kept
# learned run of the table (SOURCES, default below):
#   1. every policy.pt on VAL_EPISODES validation episodes (seed 777) at each eps of EPS;
#   2. one eps per method (the folder name without _s<seed>) by the mean of its seeds' cells
#      on validation (ties -> the smaller eps) -> docs/results/test_noise/validation.csv;
#   3. each seed at that eps, and greedily, on TEST_EPISODES test episodes (seed 12345), kept
#      as run folders that ergn_rl.report and scripts/ranking.sh read:
#      docs/results/test_noise/runs/<method>_eps<eps>_s<seed>/ (label "ergn_lstm [guide_margin,
#      eps 0.01]") and docs/results/test_noise/greedy/<method>_s<seed>/;
#   4. the table between <!-- test_noise:start/end --> in docs/results.md, and a ranking of
#      both in docs/results/test_noise/ranking/.
#       bash scripts/test_noise.sh
# Resumable: an evaluation whose summary.json exists is skipped (each is written to a temporary
# folder, then moved). Two evaluations at a time (JOBS), one thread each. Rerun after keeping
# more runs: the new ones are evaluated, the table regenerated. SOURCES overrides the runs.
set -euo pipefail
cd "$(dirname "$0")/.."
export PY=${PY:-.venv/bin/python}
export WORK=${WORK:-outputs/test_noise}   # raw evaluations (not committed)
OUT=${OUT:-docs/results/test_noise}
EPS=${EPS:-"0 0.005 0.01 0.02 0.05"}
VAL_EPISODES=${VAL_EPISODES:-100}; VAL_SEED=${VAL_SEED:-777}
TEST_EPISODES=${TEST_EPISODES:-500}; TEST_SEED=${TEST_SEED:-12345}
JOBS=${JOBS:-2}
shopt -s nullglob
# shellcheck disable=SC2206
# the table's runs: the guide_margin DQN variants' seeds 0-4 (ERGN-LSTM's from the attribution
# study) and every seed of the attempts at 885 cells (guide_margin_beacon, guide_margin_long)
K=docs/results/best_recipe/runs
sources=(${SOURCES:-docs/results/ablation/runs/q_ergn_lstm_guide_margin_s[0-4] \
  $K/q_dqn_guide_margin_s[0-4] $K/q_dgn_guide_margin_s[0-4] $K/q_ergn_guide_margin_s[0-4] \
  $K/q_*_guide_margin_beacon_s* $K/q_*_guide_margin_long_s*})
runs=()
for r in "${sources[@]}"; do [ -f "$r/policy.pt" ] && runs+=("${r%/}"); done
[ ${#runs[@]} -gt 0 ] || { echo "no kept runs with a policy.pt in: ${sources[*]}"; exit 1; }
mkdir -p "$WORK" "$OUT"

evaluate() {  # RUN EPS EPISODES SEED SPLIT: one evaluation into $WORK/SPLIT/<run>/eps<EPS>
  local dst="$WORK/$5/$(basename "$1")/eps$2"
  [ -f "$dst/summary.json" ] && return 0
  rm -rf "$dst.tmp"; mkdir -p "$dst.tmp"
  OMP_NUM_THREADS=1 MKL_NUM_THREADS=1 $PY -m ergn_rl.evaluate checkpoint="$1/policy.pt" \
    episodes="$3" seed="$4" act_epsilon="$2" gif=false out_dir="$dst.tmp" \
    hydra.run.dir="$dst.tmp" hydra.output_subdir=null > "$dst.tmp/log.txt" 2>&1 \
    || { echo "FAILED: $1 eps $2 ($5): see $dst.tmp/log.txt"; return 1; }
  rm -rf "$dst"; mv "$dst.tmp" "$dst"
  echo "$(date +%H:%M:%S) $5 $(basename "$1") eps $2: $(grep -m1 coverage_final_mean "$dst/summary.json")"
}
export -f evaluate
run_jobs() { xargs -P "$JOBS" -L 1 bash -c 'evaluate "$@"' _; }

# 1. validation: every run at every eps
for r in "${runs[@]}"; do for e in $EPS; do
  echo "$r $e $VAL_EPISODES $VAL_SEED val"
done; done | run_jobs

# 2. the choice per method -> validation.csv and chosen.txt (RUN EPS per line)
$PY scripts/test_noise_table.py choose --work "$WORK" --out "$OUT" --eps $EPS -- "${runs[@]}"

# 3. test: each run at its method's eps, and greedily
while read -r r e; do
  echo "$r $e $TEST_EPISODES $TEST_SEED test"
  [ "$e" = 0 ] || echo "$r 0 $TEST_EPISODES $TEST_SEED test"
done < "$OUT/chosen.txt" | run_jobs

# 4. run folders, the table, the ranking
$PY scripts/test_noise_table.py keep --work "$WORK" --out "$OUT" --inject docs/results.md
$PY -m ergn_rl.report "$OUT/runs" "$OUT/greedy" --ranking --out "$OUT/ranking"

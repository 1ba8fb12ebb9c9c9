#!/usr/bin/env bash
# Regenerates every number and figure of docs/results.md on a 2-core CPU (the 20-run,
# 800,000-world-step sweep about 2 h 40 min, selection and evaluation about 45 min).
#   bash scripts/paper_results.sh [SWEEP_DIR]                          everything: 4 variants x
#                                                                      seeds 0-4, current defaults
#   ARGS=train.stranded_bonus=0 bash scripts/paper_results.sh DIR      the sixth report's 20 runs
#   SEEDS=0,1,2 LSTM_SEEDS=3,4 ARGS=train.stranded_bonus=0 \
#     bash scripts/paper_results.sh DIR                                the fifth report's 14 runs
#   ARGS="train.n_step=1 train.stranded_bonus=0" \
#     bash scripts/paper_results.sh DIR                                the fourth report's 20 runs
#   ARGS="train.gamma=0.9" bash scripts/paper_results.sh DIR           extra settings for every run
#   TRAIN_ONLY=1 ALGOS=dqn,dgn bash scripts/paper_results.sh DIR        trains part of the sweep
#   FRAMES=600000 EXTEND_TO=800000 bash scripts/paper_results.sh DIR    the second report's schedule
#   SKIP_TRAIN=1 EXTEND_TO=800000 bash scripts/paper_results.sh DIR     continues a sweep, then evaluates
#   SKIP_TRAIN=1 bash scripts/paper_results.sh DIR                      re-evaluates an existing sweep
set -euo pipefail
cd "$(dirname "$0")/.."
PY=${PY:-.venv/bin/python}
SWEEP=${1:-multirun/paper}
FRAMES=${FRAMES:-800000}
ALGOS=${ALGOS:-dqn,dgn,ergn,ergn_lstm}
SEEDS=${SEEDS:-0,1,2,3,4}
LSTM_SEEDS=${LSTM_SEEDS:-}    # extra ERGN-LSTM seeds only (the fifth report: 3,4 with SEEDS=0,1,2)
ARGS=${ARGS:-}                # extra overrides for every training run

# 1. training: the variants x SEEDS, two jobs at a time (joblib launcher), one thread each;
#    every other setting is the configs' default. ALGOS=ergn_lstm trains one variant into the
#    same sweep folder (run folders are named NUM_ALGO_sSEED, so sweeps can share it); the job
#    number runs over seeds, then variants (seed 2's DQN is 8_dqn_s2 with the default lists).
#    LSTM_SEEDS then adds ERGN-LSTM seeds to the same folder (a second multirun: 0_ergn_lstm_s3...).
sweep() {  # SEEDS ALGOS
  $PY -m ergn_rl.train -m hydra/launcher=local hydra.launcher.n_jobs=2 threads=1 \
    seed="$1" algo="$2" train.total_frames="$FRAMES" \
    train.eps_frames=$((FRAMES / 2)) eval.episodes=0 hydra.sweep.dir="$SWEEP" $ARGS
}
if [ -z "${SKIP_TRAIN:-}" ]; then
  sweep "$SEEDS" "$ALGOS"
  if [ -n "$LSTM_SEEDS" ] && [[ ",$ALGOS," == *,ergn_lstm,* ]]; then
    sweep "$LSTM_SEEDS" ergn_lstm
  fi
fi
# 1b. optional: continue every run to EXTEND_TO world-steps (two at a time), e.g. the paper's
#     800,000 after a 600,000 sweep; the replay buffer refills before learning resumes
if [ -n "${EXTEND_TO:-}" ]; then
  ls -d "$SWEEP"/*_s*/ | xargs -P 2 -I{} $PY -m ergn_rl.train resume={} \
    train.total_frames="$EXTEND_TO" threads=1 train.progress=lines
fi
[ -n "${TRAIN_ONLY:-}" ] && exit 0

# 2. every run: pick its best checkpoint on 20 validation episodes (seed 777), then evaluate
#    that one on the 100 test episodes (seed 12345, GIF every 4th step) -> evaluation/, and the
#    last checkpoint on the same test episodes -> evaluation_final/ (reported beside it)
#    (REUSE_EVAL=1 skips the runs that already have both evaluations)
for run in "$SWEEP"/*_s*/; do
  if [ -n "${REUSE_EVAL:-}" ] && [ -f "$run/evaluation/summary.json" ] \
      && [ -f "$run/evaluation_final/summary.json" ]; then continue; fi
  $PY -m ergn_rl.select "$run" --episodes 20
  $PY -m ergn_rl.evaluate checkpoint="$run/checkpoints/best.pt" episodes=100 gif_every=4 \
    out_dir="$run/evaluation" hydra.run.dir="$run/evaluation"
  $PY -m ergn_rl.evaluate checkpoint="$run/checkpoints/last.pt" episodes=100 gif=false \
    out_dir="$run/evaluation_final" hydra.run.dir="$run/evaluation_final"
done

# 3. scripted baselines on the same scenario and evaluation seed
for algo in random frontier; do
  $PY -m ergn_rl.evaluate algo=$algo episodes=100 gif_every=4 \
    out_dir="$SWEEP/baselines/$algo" hydra.run.dir="$SWEEP/baselines/$algo"
done

# 4. generalisation of the best ERGN-LSTM seed (highest final coverage), no retraining:
#    N = 5 and 20, and L = 40 (the 6-bit position code of conf/env/paper.yaml fits maps up to 64)
best=$($PY - "$SWEEP" <<'PYEOF'
import json, pathlib, sys
runs = sorted(pathlib.Path(sys.argv[1]).glob("*_ergn_lstm_s*/evaluation/summary.json"))
print(max(runs, key=lambda p: json.loads(p.read_text())["coverage_final_mean"]).parent.parent)
PYEOF
)
echo "best ERGN-LSTM run: $best"
for spec in "uavs5 env.uavs=5" "uavs20 env.uavs=20" "size40 env.size=40"; do
  set -- $spec
  $PY -m ergn_rl.evaluate checkpoint="$best/checkpoints/best.pt" episodes=100 gif=false "$2" \
    label="ergn_lstm@$1" out_dir="$SWEEP/generalisation/$1" \
    hydra.run.dir="$SWEEP/generalisation/$1"
done

# 5. the report: table (mean and 95% CI across seeds) and figures, injected into the docs
$PY -m ergn_rl.report "$SWEEP" --out docs/results --inject docs/results.md --inject README.md

# 6. small artifacts next to the report: per-run logs and summaries, final checkpoints, frames
rm -rf docs/results/runs docs/results/evaluations
for run in "$SWEEP"/*_s*/; do
  name=$(basename "$run"); dst=docs/results/runs/$name; mkdir -p "$dst"
  cp "$run/metrics.csv" "$run/config.yaml" "$run/summary.json" "$dst/"
  cp "$run/evaluation/summary.json" "$dst/evaluation_summary.json"
  cp "$run/evaluation/coverage_curve.csv" "$dst/evaluation_coverage_curve.csv"
  cp "$run/evaluation_final/summary.json" "$dst/evaluation_final_summary.json"
  cp "$run/selection.csv" "$dst/"
  $PY -c "import sys, torch; from ergn_rl.training.checkpoint import save_checkpoint as s; \
c = torch.load(sys.argv[1], weights_only=True); \
s(sys.argv[2], {k: c[k] for k in ('config', 'value_net', 'counters')})" \
    "$run/checkpoints/best.pt" "$dst/policy.pt"   # the selected weights: no optimizer, no target
done
for g in "$SWEEP"/baselines/* "$SWEEP"/generalisation/*; do
  dst=docs/results/evaluations/$(basename "$g"); mkdir -p "$dst"
  cp "$g/summary.json" "$g/coverage_curve.csv" "$dst/"
done
cp "$SWEEP/baselines/random/final_frame.png" docs/results/final_frame_random.png
cp "$SWEEP/baselines/random/episode.gif" docs/results/episode_random.gif
cp "$best/evaluation/final_frame.png" docs/results/final_frame_ergn_lstm.png
cp "$best/evaluation/episode.gif" docs/results/episode_ergn_lstm.gif
bestall=$($PY - "$SWEEP" <<'PYEOF'
import json, pathlib, sys
runs = sorted(pathlib.Path(sys.argv[1]).glob("*_s*/evaluation/summary.json"))
print(max(runs, key=lambda p: json.loads(p.read_text())["coverage_final_mean"]).parent.parent)
PYEOF
)
cp "$bestall/evaluation/final_frame.png" docs/results/final_frame_best.png
cp "$bestall/evaluation/episode.gif" docs/results/episode_best.gif

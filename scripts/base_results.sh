#!/usr/bin/env bash
# The base recipe's table (docs/results.md, "The base recipe"): the paper's four variants x 5
# seeds at the paper's scale (800,000 world-steps) under recipe=base (the plain command's recipe
# before guide_margin replaced it), two runs at a time with one thread each, then selection and
# evaluation under that study's protocol (20 validation / 100 test episodes), the scripted
# baselines, the generalisation of its best ERGN-LSTM seed and the figures of that section. The
# main table is scripts/paper_results.sh.
#   bash scripts/base_results.sh [SWEEP_DIR]                   everything
#   ARGS="env.uavs=20" bash scripts/base_results.sh DIR        extra overrides for every run
#   TRAIN_ONLY=1 ALGOS=dqn,dgn SEEDS=0,1 bash scripts/base_results.sh DIR   part of the sweep
#   SKIP_TRAIN=1 bash scripts/base_results.sh DIR               re-evaluates an existing sweep
#   SKIP_TRAIN=1 REUSE_EVAL=1 bash scripts/base_results.sh DIR  only what is not yet evaluated
#   SKIP_TRAIN=1 bash scripts/base_results.sh                   with no sweep on this machine:
#     the table and figures again from the kept runs and evaluations (docs/results/runs,
#     docs/results/evaluations), which are all the report reads
# The attribution study is scripts/ablation.sh.
set -euo pipefail
cd "$(dirname "$0")/.."
PY=${PY:-.venv/bin/python}
SWEEP=${1:-multirun/paper}
FRAMES=${FRAMES:-800000}
ALGOS=${ALGOS:-dqn,dgn,ergn,ergn_lstm}
SEEDS=${SEEDS:-0,1,2,3,4}
ARGS=${ARGS:-}                # extra overrides for every training run

# 1. training: the variants x SEEDS, two jobs at a time (joblib launcher), one thread each;
#    recipe=base, every other setting the configs' default. Run folders are
#    NUM_ALGO_RECIPE_sSEED; a job
#    whose folder already holds a run is refused (so a rerun never overwrites one), and an
#    interrupted run continues, exactly, with `resume=RUN_DIR`.
if [ -z "${SKIP_TRAIN:-}" ]; then
  $PY -m ergn_rl.train -m hydra/launcher=local hydra.launcher.n_jobs=2 threads=1 \
    seed="$SEEDS" algo="$ALGOS" loop.total_frames="$FRAMES" eval.episodes=0 \
    loop.progress=lines hydra.sweep.dir="$SWEEP" recipe=base $ARGS
fi
[ -n "${TRAIN_ONLY:-}" ] && exit 0

if [ -d "$SWEEP" ]; then   # (steps 2-5 need the sweep; without it, step 6 alone)
  # 2. every run: pick its best checkpoint on 20 validation episodes (seed 777), then evaluate
  #    that one on the 100 test episodes (seed 12345, GIF every 4th step) -> evaluation/, and the
  #    last checkpoint on the same test episodes -> evaluation_final/ (reported beside it)
  #    (REUSE_EVAL=1 skips the runs that already have both evaluations)
  # the protocol of the committed tables (select_and_evaluate.sh's defaults are 100 / 500)
  export PY REUSE_EVAL VAL_EPISODES=${VAL_EPISODES:-20} TEST_EPISODES=${TEST_EPISODES:-100}
  ls -d "$SWEEP"/*_s*/ | xargs -P 2 -I{} bash scripts/select_and_evaluate.sh {}

  # 3. scripted baselines on the same scenario and evaluation seed
  for algo in random local_frontier frontier; do
    [ -n "${REUSE_EVAL:-}" ] && [ -f "$SWEEP/baselines/$algo/summary.json" ] && continue
    $PY -m ergn_rl.evaluate algo=$algo episodes=100 gif_every=4 \
      out_dir="$SWEEP/baselines/$algo" hydra.run.dir="$SWEEP/baselines/$algo"
  done

  # 4. generalisation of the best ERGN-LSTM seed (highest final coverage), no retraining:
  #    N = 5 and 20, and L = 40 (scripts/generalise.sh)
  best=$($PY scripts/best_run.py "$SWEEP/*_ergn_lstm_*s*/evaluation/summary.json")
  echo "best ERGN-LSTM run: $best"
  PY=$PY bash scripts/generalise.sh "$best/checkpoints/best.pt" "$SWEEP/generalisation" ergn_lstm

  # 5. small artifacts next to the report: per-run logs and summaries, final checkpoints, frames
  rm -rf docs/results/runs docs/results/evaluations
  for run in "$SWEEP"/*_s*/; do
    PY=$PY bash scripts/keep_run.sh "$run" "docs/results/runs/$(basename "$run")"
  done
  for g in "$SWEEP"/baselines/* "$SWEEP"/generalisation/*; do
    dst=docs/results/evaluations/$(basename "$g"); mkdir -p "$dst"
    cp "$g/summary.json" "$g/coverage_curve.csv" "$g/healthy_curve.csv" "$dst/"
  done
  cp "$SWEEP/baselines/random/final_frame.png" docs/results/final_frame_random.png
  cp "$SWEEP/baselines/random/episode.gif" docs/results/episode_random.gif
  cp "$best/evaluation/final_frame.png" docs/results/final_frame_ergn_lstm.png
  cp "$best/evaluation/episode.gif" docs/results/episode_ergn_lstm.gif
  bestall=$($PY scripts/best_run.py "$SWEEP/*_s*/evaluation/summary.json")
  cp "$bestall/evaluation/final_frame.png" docs/results/final_frame_best.png
  cp "$bestall/evaluation/episode.gif" docs/results/episode_best.gif
fi

# 6. the report from the kept files: table (mean and 95% CI across seeds) and figures,
#    injected into docs/results.md
$PY -m ergn_rl.report docs/results/runs docs/results/evaluations --out docs/results \
  --inject docs/results.md --name base

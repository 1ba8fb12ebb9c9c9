#!/usr/bin/env bash
# One training run: pick its best checkpoint on VAL_EPISODES validation episodes (default 100,
# seed 777), evaluate that one on TEST_EPISODES test episodes (default 500, seed 12345, GIF every
# 4th step) -> RUN/evaluation, and the last checkpoint on the same episodes -> RUN/evaluation_final.
#   bash scripts/select_and_evaluate.sh RUN
# (REUSE_EVAL=1: skip a run that already has both evaluations). The studies committed before this
# protocol (main table, attribution, paper information, guide_margin) were picked on 20 and
# tested on 100: their scripts pass VAL_EPISODES=20 TEST_EPISODES=100 until they are rerun.
set -euo pipefail
PY=${PY:-.venv/bin/python}
run=${1%/}
VAL_EPISODES=${VAL_EPISODES:-100}
TEST_EPISODES=${TEST_EPISODES:-500}
if [ ! -f "$run/checkpoints/final.pt" ] && [ ! -f "$run/checkpoints/best.pt" ]; then
  echo "skip $run: training has not finished (no checkpoints/final.pt)"; exit 0
fi
# (a run kept as its selected policy only, checkpoints/best.pt and selection.csv, is evaluated
#  as it is: there is nothing to select from and no last checkpoint)
if [ -n "${REUSE_EVAL:-}" ] && [ -f "$run/evaluation/summary.json" ] \
    && { [ -f "$run/evaluation_final/summary.json" ] || [ ! -f "$run/checkpoints/last.pt" ]; }
then exit 0; fi
if [ -f "$run/checkpoints/last.pt" ]; then
  OMP_NUM_THREADS=1 $PY -m ergn_rl.select "$run" --episodes "$VAL_EPISODES"
fi
OMP_NUM_THREADS=1 $PY -m ergn_rl.evaluate checkpoint="$run/checkpoints/best.pt" episodes="$TEST_EPISODES" \
  gif_every=4 out_dir="$run/evaluation" hydra.run.dir="$run/evaluation"
if [ -f "$run/checkpoints/last.pt" ]; then
  OMP_NUM_THREADS=1 $PY -m ergn_rl.evaluate checkpoint="$run/checkpoints/last.pt" episodes="$TEST_EPISODES" \
    gif=false out_dir="$run/evaluation_final" hydra.run.dir="$run/evaluation_final"
fi

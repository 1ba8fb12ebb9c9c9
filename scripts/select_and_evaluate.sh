#!/usr/bin/env bash
# One training run: pick its best checkpoint on 20 validation episodes (seed 777), evaluate that
# one on the 100 test episodes (seed 12345, GIF every 4th step) -> RUN/evaluation, and the last
# checkpoint on the same episodes -> RUN/evaluation_final.   bash scripts/select_and_evaluate.sh RUN
# (REUSE_EVAL=1: skip a run that already has both evaluations)
set -euo pipefail
PY=${PY:-.venv/bin/python}
run=${1%/}
if [ ! -f "$run/checkpoints/final.pt" ] && [ ! -f "$run/checkpoints/best.pt" ]; then
  echo "skip $run: training has not finished (no checkpoints/final.pt)"; exit 0
fi
# (a run kept as its selected policy only, checkpoints/best.pt and selection.csv, is evaluated
#  as it is: there is nothing to select from and no last checkpoint)
if [ -n "${REUSE_EVAL:-}" ] && [ -f "$run/evaluation/summary.json" ] \
    && { [ -f "$run/evaluation_final/summary.json" ] || [ ! -f "$run/checkpoints/last.pt" ]; }
then exit 0; fi
if [ -f "$run/checkpoints/last.pt" ]; then
  OMP_NUM_THREADS=1 $PY -m ergn_rl.select "$run" --episodes 20
fi
OMP_NUM_THREADS=1 $PY -m ergn_rl.evaluate checkpoint="$run/checkpoints/best.pt" episodes=100 \
  gif_every=4 out_dir="$run/evaluation" hydra.run.dir="$run/evaluation"
if [ -f "$run/checkpoints/last.pt" ]; then
  OMP_NUM_THREADS=1 $PY -m ergn_rl.evaluate checkpoint="$run/checkpoints/last.pt" episodes=100 \
    gif=false out_dir="$run/evaluation_final" hydra.run.dir="$run/evaluation_final"
fi

#!/usr/bin/env bash
# Generalisation without retraining: a selected policy (a run's checkpoints/best.pt, or a kept
# run's policy.pt) on the test episodes (EPISODES, default 100; seed 12345) at N = 5 and N = 20
# UAVs and on a 40 x 40 map (the 6-bit position code of conf/env/paper.yaml fits maps up to 64)
# -> OUT/uavs5, OUT/uavs20, OUT/size40, labelled NAME@uavs5 etc. (the report's generalisation
# rows).
#   bash scripts/generalise.sh POLICY OUT NAME     (REUSE_EVAL=1: skip those already there)
set -euo pipefail
PY=${PY:-.venv/bin/python}
if [ $# -ne 3 ] || [ ! -f "$1" ]; then
  echo "usage: bash scripts/generalise.sh POLICY OUT NAME  (POLICY: a .pt checkpoint)" >&2
  exit 2
fi
policy=$1; out=${2%/}; name=$3
for spec in "uavs5 env.uavs=5" "uavs20 env.uavs=20" "size40 env.size=40"; do
  set -- $spec
  [ -n "${REUSE_EVAL:-}" ] && [ -f "$out/$1/summary.json" ] && continue
  $PY -m ergn_rl.evaluate checkpoint="$policy" episodes="${EPISODES:-100}" gif=false "$2" \
    label="$name@$1" out_dir="$out/$1" hydra.run.dir="$out/$1"
done

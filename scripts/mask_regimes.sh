#!/usr/bin/env bash
# Where the rescue mask matters (docs/results.md, "The mask where rescue groups are large"): DGN
# against ERGN under the default recipe (guide_margin), 10 seeds each, in the two regimes where
# the untrained mask grid (scripts/mask_grid.py) finds ERGN's mask rows furthest from DGN's
# adjacency rows: communication range 8 with breakdowns at fault_rate 0.02, at the paper's density
# with N = 20 on 42 x 42 (17-27 % of rows differ) and N = 40 on 60 x 60. 800,000 world-steps each,
# as at the paper's scale. Each run goes through the studies' queue (two at a time, one thread
# each; resumable) into SWEEP, is picked on 100 validation episodes and measured on 500 test
# episodes of its own regime (select_and_evaluate.sh), and is kept under
# docs/results/mask_regimes/REGIME/runs/ (a kept run is not trained again); then one table per
# regime of ERGN against DGN (the difference with its Welch 95 % interval over seeds).
#   bash scripts/mask_regimes.sh [SWEEP_DIR]          (default multirun/mask_regimes)
#   REGIMES=n20 SEEDS=0,1,2,3,4 bash scripts/mask_regimes.sh     one regime, some seeds
#   SKIP_TRAIN=1 bash scripts/mask_regimes.sh                    keep and report what is trained
set -euo pipefail
cd "$(dirname "$0")/.."
PY=${PY:-.venv/bin/python}
SWEEP=${1:-multirun/mask_regimes}
REGIMES=${REGIMES:-n20,n40}
SEEDS=${SEEDS:-0,1,2,3,4,5,6,7,8,9}
DOC=docs/results/mask_regimes
declare -A SCENARIO=(
  [n20]="env.uavs=20 env.size=42 env.comm_range=8 env.fault_rate=0.02"
  [n40]="env.uavs=40 env.size=60 env.comm_range=8 env.fault_rate=0.02"
)
for r in ${REGIMES//,/ }; do
  [ -n "${SCENARIO[$r]:-}" ] || { echo "REGIMES: unknown regime '$r' (allowed: n20, n40)" >&2; exit 2; }
done

jobs=$(mktemp)
trap 'rm -f "$jobs"' EXIT
for r in ${REGIMES//,/ }; do
  for s in ${SEEDS//,/ }; do for a in dgn ergn; do
    echo "q_${a}_guide_margin_${r}_s$s algo=$a recipe=guide_margin seed=$s ${SCENARIO[$r]}"
  done; done > "$jobs"
  PY=$PY bash scripts/train_and_keep.sh "$jobs" "$SWEEP" "$DOC/$r/runs" "q_*_guide_margin_${r}_s*"
  [ -d "$DOC/$r/runs" ] || continue   # nothing kept yet
  $PY -m ergn_rl.report "$DOC/$r/runs" --against algo=dgn --name "mask_regime_$r" \
    --out "$DOC/$r" --inject docs/results.md
done

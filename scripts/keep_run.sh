#!/usr/bin/env bash
# The small artifacts of one evaluated training run, into DST: config, metrics, selection,
# summaries, the test evaluation's curves (cells and healthy UAVs per step) and per-episode
# rows, and the selected policy as a slim checkpoint.
#   bash scripts/keep_run.sh RUN_DIR DST_DIR
set -euo pipefail
PY=${PY:-.venv/bin/python}
run=${1%/}; dst=$2
mkdir -p "$dst"
cp "$run/metrics.csv" "$run/config.yaml" "$run/selection.csv" "$dst/"
# a resumed run names the checkpoint it resumed from: as the checkout names it, never absolute
$PY - "$dst/config.yaml" <<'PYEOF'
import re, sys
from pathlib import Path
from ergn_rl.evaluation.outputs import portable
path = Path(sys.argv[1])
text = path.read_text()
new = re.sub(r"^resume: (/\S+)$", lambda m: f"resume: {portable(m.group(1))}", text, flags=re.M)
if new != text:
    path.write_text(new)
PYEOF
cp "$run/evaluation/summary.json" "$dst/evaluation_summary.json"
cp "$run/evaluation/coverage_curve.csv" "$dst/evaluation_coverage_curve.csv"
if [ -f "$run/evaluation/healthy_curve.csv" ]; then   # (evaluations older than it have none)
  cp "$run/evaluation/healthy_curve.csv" "$dst/evaluation_healthy_curve.csv"
fi
cp "$run/evaluation/episodes.csv" "$dst/evaluation_episodes.csv"
if [ -f "$run/summary.json" ]; then cp "$run/summary.json" "$dst/"; fi
if [ -f "$run/evaluation_final/summary.json" ]; then
  cp "$run/evaluation_final/summary.json" "$dst/evaluation_final_summary.json"
fi
$PY -c "import sys; from ergn_rl.policies.checkpoint import slim; slim(*sys.argv[1:])" \
  "$run/checkpoints/best.pt" "$dst/policy.pt"   # the selected weights: no optimizer, no target

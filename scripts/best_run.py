"""Print the run folder whose evaluation explored the most cells at the last step.
    python scripts/best_run.py GLOB [GLOB ...]
GLOB: evaluation summaries, e.g. "multirun/x/*_ergn_lstm_*/evaluation/summary.json" (a run as
trained) or "docs/results/ablation/runs/*/evaluation_summary.json" (a kept run); the run folder
is the nearest folder above the summary with a config.yaml."""

import glob
import json
import sys
from pathlib import Path

paths = [Path(p) for pattern in sys.argv[1:] for p in glob.glob(pattern)]
if not paths:
    sys.exit(f"no evaluation summaries match {' '.join(sys.argv[1:])}")
best = max(paths, key=lambda p: json.loads(p.read_text())["coverage_final_mean"])
print(next(d for d in best.parents if (d / "config.yaml").exists()))

"""Print the run folder with the best score: the most cells at the last step.
    python scripts/best_run.py GLOB [GLOB ...]
GLOB: evaluation summaries, e.g. "multirun/x/*_ergn_lstm_*/evaluation/summary.json" (a run as
trained) or "docs/results/ablation/runs/*/evaluation_summary.json" (a kept run), scored on their
test episodes; or selection files ("docs/results/best_recipe/runs/q_dgn_*/selection.csv"),
scored by the selected checkpoint's validation episodes (to pick a run without looking at its
test episodes). The run folder is the nearest folder above the file with a config.yaml."""

import csv
import glob
import json
import sys
from pathlib import Path


def score(path: Path) -> float:
    if path.suffix == ".csv":  # ergn_rl.select's table: the selected checkpoint's validation cells
        rows = [r for r in csv.DictReader(path.open()) if r["selected"] == "True"]
        return float(rows[0]["coverage_final"])
    return json.loads(path.read_text())["coverage_final_mean"]


paths = [Path(p) for pattern in sys.argv[1:] for p in glob.glob(pattern)]
if not paths:
    sys.exit(f"no evaluation summaries match {' '.join(sys.argv[1:])}")
best = max(paths, key=score)
print(next(d for d in best.parents if (d / "config.yaml").exists()))

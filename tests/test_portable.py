"""Committed artefacts name paths relative to their run directory or the repository, never
absolute ones; ``scripts/portable_paths.py`` rewrites older summaries without touching a number."""

from __future__ import annotations

import importlib.util
import json
import shutil

from ergn_rl.evaluation.outputs import portable
from ergn_rl.report import make_report
from tests.conftest import ROOT

RESULTS = ROOT / "docs" / "results"
_spec = importlib.util.spec_from_file_location("portable_paths", ROOT / "scripts/portable_paths.py")
portable_paths = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(portable_paths)


def test_no_committed_result_names_an_absolute_path():
    assert portable_paths.absolute_paths(RESULTS) == []


def test_the_rewrite_changes_only_the_two_paths_and_is_idempotent(tmp_path):
    summary = tmp_path / "summary.json"
    data = {"run_dir": "/work/x/multirun/7_dgn_s3", "checkpoint":
            "/work/x/multirun/7_dgn_s3/checkpoints/final.pt", "frames": 800000,
            "train_seconds": 2817.123456789012, "eval": {"coverage_final_mean": 612.83}}
    summary.write_text(json.dumps(data, indent=2))
    assert len(portable_paths.absolute_paths(tmp_path)) == 2
    assert portable_paths.fix_summary(summary)
    text = summary.read_text()
    assert json.loads(text) == {**data, "run_dir": ".", "checkpoint": "checkpoints/final.pt"}
    assert '"train_seconds": 2817.123456789012' in text
    assert not portable_paths.fix_summary(summary) and summary.read_text() == text
    assert portable_paths.absolute_paths(tmp_path) == []


def test_paths_are_named_relative_to_the_repository_or_by_name(tmp_path, monkeypatch):
    monkeypatch.chdir(ROOT)
    assert portable(RESULTS / "runs") == "docs/results/runs"
    assert portable(tmp_path / "sweep") == "sweep"
    shutil.copytree(RESULTS / "evaluations" / "frontier", tmp_path / "sweep" / "frontier")
    report, _ = make_report(tmp_path / "sweep", tmp_path / "report")
    assert report.read_text().startswith("# Results from `sweep`")

"""ergn_rl.report's folder: a report run again over fewer runs leaves no curve of a row it
no longer has (the committed results folders hold their report's curves only)."""

from __future__ import annotations

import shutil

from ergn_rl.report import make_report
from tests.conftest import ROOT

EVALUATIONS = ROOT / "docs" / "results" / "evaluations"


def test_a_rerun_drops_the_curves_of_rows_it_no_longer_has(tmp_path):
    sweep, out = tmp_path / "sweep", tmp_path / "report"
    for name in ("frontier", "local_frontier"):
        shutil.copytree(EVALUATIONS / name, sweep / name)
    make_report(sweep, out)
    assert {p.name for p in out.glob("curve_*.csv")} == {"curve_frontier.csv",
                                                          "curve_local_frontier.csv"}
    (out / "notes.txt").write_text("not a curve")
    shutil.rmtree(sweep / "local_frontier")
    make_report(sweep, out)
    assert [p.name for p in out.glob("curve_*.csv")] == ["curve_frontier.csv"]
    assert (out / "notes.txt").read_text() == "not a curve"


def test_a_kept_runs_healthy_curve_is_found_beside_its_coverage_curve(tmp_path):
    """A kept run (scripts/keep_run.sh) holds evaluation_coverage_curve.csv and
    evaluation_healthy_curve.csv; the report draws healthy UAVs per step from the second."""
    run = tmp_path / "sweep" / "q_dgn_guide_margin_s0"
    shutil.copytree(ROOT / "docs" / "results" / "best_recipe" / "runs" / run.name, run,
                    ignore=shutil.ignore_patterns("policy.pt"))
    assert (run / "evaluation_healthy_curve.csv").is_file()
    make_report(tmp_path / "sweep", tmp_path / "report")
    healthy = (tmp_path / "report" / "healthy_dgn [guide_margin].csv").read_text().splitlines()
    assert healthy[0] == "step,mean,std,ci95" and healthy[1].startswith("0,10.0")
    assert (tmp_path / "report" / "healthy_per_step.png").is_file()

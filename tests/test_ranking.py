"""The ranking: rliable's statistics (held equal to rliable's own metric functions), hand-worked
probabilities of improvement, the two spreads, marl-eval's layout and the report's --ranking."""

from __future__ import annotations

import json

import numpy as np
import pytest
import yaml
from hypothesis import given, settings
from hypothesis import strategies as st
from rliable import metrics

from ergn_rl.evaluation.aggregate import (
    episode_set_sd,
    holds,
    improvement,
    interval_estimates,
    iqm_and_mean,
    prob_improvement,
)
from ergn_rl.evaluation.marl_eval import marl_eval_json
from ergn_rl.evaluation.ranking import rank_methods, ranking_table
from ergn_rl.report import find_runs
from ergn_rl.report import main as report_main

# scores on a coarse grid, so that ties happen
scores_matrix = st.integers(1, 12).flatmap(lambda runs: st.lists(
    st.lists(st.integers(0, 6), min_size=2, max_size=2), min_size=runs, max_size=runs))


@settings(max_examples=60, deadline=None)
@given(scores_matrix)
def test_iqm_and_mean_equal_rliables(rows):
    x = np.array(rows, dtype=float) / 6
    ours = iqm_and_mean(x)
    assert ours[0] == pytest.approx(metrics.aggregate_iqm(x))
    assert ours[1] == pytest.approx(metrics.aggregate_mean(x))


@settings(max_examples=60, deadline=None)
@given(scores_matrix, scores_matrix)
def test_probability_of_improvement_equals_rliables(a, b):
    x, y = np.array(a, dtype=float), np.array(b, dtype=float)
    assert prob_improvement(x, y) == pytest.approx(metrics.probability_of_improvement(x, y))
    assert prob_improvement(x, y) + prob_improvement(y, x) == pytest.approx(1.0)


def test_probability_of_improvement_by_hand():
    # x = (1, 2) against y = (2, 3): of the four pairs only 2 vs 2 is not a loss, a tie: 0.5 / 4
    assert prob_improvement(np.array([[1.0], [2.0]]), np.array([[2.0], [3.0]])) == 0.125
    same = np.array([[0.3], [0.3]])
    assert prob_improvement(same, same) == 0.5


def test_intervals_are_reproducible_and_leave_numpys_generator_alone():
    scores = {"a": np.array([[0.80], [0.83], [0.85], [0.86], [0.90]]),
              "b": np.array([[0.60], [0.75], [0.78], [0.80], [0.95]])}
    np.random.seed(3)
    before = np.random.get_state()[1].copy()
    first = interval_estimates(scores, reps=300, seed=7)
    assert (np.random.get_state()[1] == before).all()
    assert interval_estimates(scores, reps=300, seed=7) == first
    e = first["a"]
    assert e["runs"] == 5 and e["iqm"] == pytest.approx((0.83 + 0.85 + 0.86) / 3)
    assert e["iqm_lo"] <= e["iqm"] <= e["iqm_hi"] and e["mean_lo"] <= e["mean"] <= e["mean_hi"]
    apart = improvement({"hi": scores["a"] + 1, "lo": scores["a"]}, reps=300)
    assert [(p["x"], p["y"], p["p"]) for p in apart] == [("hi", "lo", 1.0), ("lo", "hi", 0.0)]
    assert all(holds(p) for p in apart)
    assert not holds({"lo": 0.3, "hi": 0.8})


def test_episode_set_sd_by_hand():
    # sets of 2: means 1, 3, 5 -> sd 2; the odd seventh episode is left out
    assert episode_set_sd(np.array([0, 2, 2, 4, 4, 6, 100.0]), set_size=2) == pytest.approx(2.0)
    assert np.isnan(episode_set_sd(np.arange(150.0)))  # one whole set of 100: no spread


def test_rank_methods_orders_by_iqm_and_reports_both_spreads():
    rng = np.random.default_rng(0)
    eps = [rng.integers(700, 900, 200).astype(float) for _ in range(3)]
    runs = {"strong": [{"score": float(e.mean()) + 40, "episodes": e + 40} for e in eps],
            "weak": [{"score": float(e.mean()), "episodes": e} for e in eps],
            "single": [{"score": 999.0, "episodes": None}]}  # one run: not ranked
    rows, pairs = rank_methods(runs, cells=900, reps=200)
    assert [r["method"] for r in rows] == ["strong", "weak"]
    assert rows[0]["iqm"] == pytest.approx(rows[1]["iqm"] + 40)
    assert rows[0]["seed_sd"] == pytest.approx(np.std([e.mean() for e in eps], ddof=1))
    assert rows[0]["episode_set_sd"] == pytest.approx(
        np.mean([e.reshape(2, 100).mean(1).std(ddof=1) for e in eps]))
    assert rows[0]["episodes"] == 200
    assert [(p["x"], p["y"], p["p"]) for p in pairs] == [("strong", "weak", 1.0)]
    assert ranking_table(rows).splitlines()[2].startswith("| 1 | strong | 3 | ")


def test_marl_eval_layout():
    cols = {"episode_return": [1.0, -1.0], "coverage_final": [900.0, 450.0],
            "repaired": [3.0, 4.0], "healthy_100": [9.0, 8.0], "faults": [5.0, 5.0]}
    out = marl_eval_json({"dgn": [{"seed": 2, "frames": 800_000, "episodes": cols}]}, cells=900)
    run = out["uav_exploration"]["L30_N10"]["dgn"]["run_2"]
    assert run["step_0"] == {"step_count": 800_000, "return": [1.0, -1.0],
                             "coverage": [1.0, 0.5], "repaired": [3.0, 4.0],
                             "healthy_100": [9.0, 8.0]}
    assert run["absolute_metrics"] == {k: v for k, v in run["step_0"].items()
                                       if k != "step_count"}


def _kept_run(path, algo, recipe, seed, episodes):
    """A kept run folder (scripts/keep_run.sh) with its per-episode rows."""
    path.mkdir(parents=True)
    (path / "config.yaml").write_text(yaml.safe_dump(
        {"seed": seed, "algo": {"name": algo}, "recipe_name": recipe}))
    (path / "metrics.csv").write_text("frames,coverage\n1600,100\n")
    (path / "summary.json").write_text(json.dumps({"frames": 1600}))
    (path / "evaluation_summary.json").write_text(json.dumps(
        {"label": algo, "cells": 900, "coverage_final_mean": float(np.mean(episodes)),
         "repaired_mean": 70.0, "full_fraction": 0.0}))
    rows = ["episode,coverage_final,repaired,episode_return,healthy_100"]
    rows += [f"{i},{c},70,1.5,9" for i, c in enumerate(episodes)]
    (path / "evaluation_episodes.csv").write_text("\n".join(rows) + "\n")


def test_report_ranking_writes_injects_and_rejects(tmp_path, capsys):
    runs = tmp_path / "runs"
    for seed in range(3):
        _kept_run(runs / f"a{seed}", "ergn", "guide_margin", seed, [800 + seed] * 200)
        _kept_run(runs / f"b{seed}", "dgn", "default", seed, [700 + 10 * seed] * 200)
    baseline = tmp_path / "evaluations" / "frontier"
    baseline.mkdir(parents=True)
    (baseline / "summary.json").write_text(json.dumps(
        {"label": "frontier", "cells": 900, "coverage_final_mean": 884.5}))
    page = tmp_path / "page.md"
    page.write_text("# Results\n<!-- ranking:start -->\nPLACEHOLDER\n<!-- ranking:end -->\n")
    out = tmp_path / "out"
    report_main([str(runs), str(tmp_path / "evaluations"), "--ranking", "--out", str(out),
                 "--inject", str(page)])
    text = page.read_text()
    assert "PLACEHOLDER" not in text
    assert "| 1 | ergn [guide_margin] | 3 | 801.0 [800.0, 802.0] |" in text
    assert "| ergn [guide_margin] | dgn [base] | **1.00 [1.00, 1.00]** | yes |" in text
    assert "frontier 884.5" in text
    marl = json.loads((out / "marl_eval.json").read_text())
    assert sorted(marl["uav_exploration"]["L30_N10"]) == ["dgn [base]", "ergn [guide_margin]"]
    assert len(marl["uav_exploration"]["L30_N10"]["dgn [base]"]["run_1"]["absolute_metrics"]
               ["coverage"]) == 200
    for name in ("ranking.png", "ranking_improvement.png", "ranking.csv", "ranking.md"):
        assert (out / name).stat().st_size > 0
    with pytest.raises(SystemExit):
        report_main([str(runs), "--ranking", "--against", "recipe=base"])
    assert "--ranking and --against are two different reports" in capsys.readouterr().err


def test_a_seed_rerun_in_a_later_folder_replaces_the_earlier_run(tmp_path, capsys):
    """A study rerun under a newer protocol (docs/results/ablation/runs, then
    best_recipe/runs): the later folder's run of a seed is the one reported, whichever order
    the paths sort in."""
    old, new = tmp_path / "z_old", tmp_path / "a_new"
    for seed in range(3):
        _kept_run(old / f"r{seed}", "ergn", "guide_margin", seed, [700.0] * 10)
    _kept_run(new / "r0", "ergn", "guide_margin", 0, [900.0] * 10)
    training, _ = find_runs([old, new])
    runs = training["ergn [guide_margin]"]
    assert sorted((r["seed"], r["eval"]["coverage_final_mean"]) for r in runs) == [
        (0, 900.0), (1, 700.0), (2, 700.0)]
    assert "replaces" in capsys.readouterr().err
    training, _ = find_runs([new, old])  # the other order: the old folder is the later one
    assert {r["eval"]["coverage_final_mean"] for r in training["ergn [guide_margin]"]} == {700.0}


def test_a_method_whose_runs_had_different_test_episodes_says_so():
    runs = {"a": [{"score": 800.0 + s, "episodes": [800.0 + s] * n} for s, n in
                  enumerate((100, 500, 500))],
            "b": [{"score": 700.0 + s, "episodes": [700.0 + s] * 500} for s in range(3)]}
    rows, _ = rank_methods(runs, cells=900, reps=50)
    assert {r["method"]: r["episodes"] for r in rows} == {"a": "100-500", "b": 500}
    assert "| 100-500 |" in ranking_table(rows)

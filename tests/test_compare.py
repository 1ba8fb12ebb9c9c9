"""Comparison tables: Welch differences by hand, reference rows, and the report's --against."""

from __future__ import annotations

import json
import math

import pytest
import yaml
from hypothesis import given, settings
from hypothesis import strategies as st

from ergn_rl.evaluation import diff_ci, t_critical
from ergn_rl.evaluation.compare import (
    compare_groups,
    comparison_table,
    parse_against,
    split_label,
)
from ergn_rl.report import main as report_main


def _evals(*cells):
    return [{"coverage_final_mean": c, "repaired_mean": c / 10} for c in cells]


def test_welch_difference_by_hand():
    d = diff_ci([1.0, 2.0, 3.0], [4.0, 6.0])
    # var/n: 1/3 and 2/2; df = (4/3)^2 / ((1/3)^2/2 + 1^2/1) = 32/19 -> 1
    assert d["diff"] == -3.0 and d["df"] == pytest.approx(32 / 19)
    assert d["ci95"] == pytest.approx(12.706 * math.sqrt(4 / 3))


def test_welch_with_equal_sizes_and_variances_is_the_pooled_t():
    d = diff_ci([1.0, 2.0, 3.0], [2.0, 3.0, 4.0])
    assert d["df"] == pytest.approx(4.0)
    assert d["ci95"] == pytest.approx(t_critical(4) * math.sqrt(2 / 3))


def test_welch_needs_two_values_a_side():
    assert math.isnan(diff_ci([1.0], [1.0, 2.0])["ci95"])


@settings(max_examples=50, deadline=None)
@given(st.lists(st.floats(-1e3, 1e3), min_size=2, max_size=6),
       st.lists(st.floats(-1e3, 1e3), min_size=2, max_size=6))
def test_welch_is_antisymmetric(a, b):
    ab, ba = diff_ci(a, b), diff_ci(b, a)
    assert ab["diff"] == pytest.approx(-ba["diff"], abs=1e-9)
    assert ab["ci95"] == pytest.approx(ba["ci95"], nan_ok=True)


def test_labels_and_against_parse():
    assert split_label("dgn [no_guide]") == ("dgn", "no_guide")
    assert split_label("ergn_lstm") == ("ergn_lstm", "unnamed")  # older than recipes
    assert parse_against("algo=dgn") == ("algo", "dgn")
    with pytest.raises(ValueError, match="recipe=NAME or algo=NAME"):
        parse_against("seed=1")


def test_rows_sit_beside_their_variants_reference():
    groups = {"dgn [base]": _evals(700, 720, 740), "dgn [no_guide]": _evals(500, 520, 540),
              "dgn [one_step]": _evals(690, 730, 740), "dqn [base]": _evals(600, 610),
              "ergn [paper]": _evals(300, 310)}  # no ergn reference: dropped
    rows = compare_groups(groups, "recipe=base", order=("one_step",))
    assert [(r["algo"], r["recipe"]) for r in rows] == [
        ("dgn", "base"), ("dgn", "one_step"), ("dgn", "no_guide")]  # dqn: reference only
    no_guide = rows[2]
    assert no_guide["coverage_final_diff"] == pytest.approx(-200.0)
    assert no_guide["coverage_final_diff_ci95"] == pytest.approx(
        diff_ci([500, 520, 540], [700, 720, 740])["ci95"])
    table = comparison_table(rows).splitlines()
    assert "| ref. |" in table[2]
    assert "**-200.0 ± " in table[4]       # the interval excludes 0: bold
    assert "**" not in table[3]            # one_step's interval covers 0


def test_rows_sit_beside_their_recipes_reference_variant():
    groups = {"dgn [paper_obs]": _evals(500, 520), "ergn [paper_obs]": _evals(560, 600),
              "dgn [base]": _evals(700, 720), "ergn [base]": _evals(710, 730)}
    rows = compare_groups(groups, "algo=dgn", order=("base", "paper_obs"))
    assert [(r["algo"], r["recipe"], r["is_reference"]) for r in rows] == [
        ("dgn", "base", True), ("ergn", "base", False),
        ("dgn", "paper_obs", True), ("ergn", "paper_obs", False)]
    assert rows[3]["coverage_final_diff"] == pytest.approx(70.0)


def _kept_run(path, algo, recipe, seed, cells):
    """A run folder as scripts/keep_run.sh leaves it (no checkpoints, flat evaluation files)."""
    path.mkdir(parents=True)
    (path / "config.yaml").write_text(yaml.safe_dump(
        {"seed": seed, "algo": {"name": algo}, "recipe_name": recipe}))
    (path / "metrics.csv").write_text("frames,coverage\n1600,100\n")
    (path / "evaluation_summary.json").write_text(json.dumps(
        {"label": algo, "coverage_final_mean": cells, "repaired_mean": 70.0,
         "full_fraction": 0.0}))


def test_report_injects_at_its_named_markers(tmp_path):
    runs = tmp_path / "runs"
    for seed, cells in enumerate((800.0, 840.0)):
        _kept_run(runs / f"{seed}_gm", "ergn_lstm", "guide_margin", seed, cells)
    page = tmp_path / "page.md"
    page.write_text("<!-- results:start -->\nmain\n<!-- results:end -->\n"
                    "<!-- push:start -->\nold\n<!-- push:end -->\n"
                    "<!-- push_seeds:start -->\nold\n<!-- push_seeds:end -->\n")
    report_main([str(runs), "--name", "push", "--out", str(tmp_path / "out"),
                 "--inject", str(page)])
    text = page.read_text()
    assert "main" in text and "old" not in text  # the main table's markers are left alone
    assert "| ergn_lstm [guide_margin] | 2 | 820.0 ± " in text
    assert "| ergn_lstm [guide_margin] | 800 / 70.0 | 840 / 70.0 |" in text


def test_report_against_writes_injects_and_rejects(tmp_path, capsys):
    """Runs that recorded ``default`` (the base recipe's name before the rename) are ``base``."""
    main, study = tmp_path / "runs", tmp_path / "ablation" / "runs"
    for seed, cells in enumerate((700.0, 720.0, 740.0)):
        _kept_run(main / f"{seed}_dgn", "dgn", "default", seed, cells)
        _kept_run(study / f"{seed}_dgn_ng", "dgn", "no_guide", seed, cells - 200)
        _kept_run(main / f"{seed}_dqn", "dqn", "default", seed, cells)          # --only drops
        _kept_run(study / f"{seed}_dqn_ng", "dqn", "no_guide", seed, cells)     # these two
    page = tmp_path / "page.md"
    page.write_text("intro\n<!-- attribution:start -->\nold\n<!-- attribution:end -->\n"
                    "<!-- attribution_seeds:start -->\nold\n<!-- attribution_seeds:end -->\n")
    report_main([str(main), str(study), "--against", "recipe=base", "--name", "attribution",
                 "--out", str(tmp_path / "out"), "--inject", str(page), "--only", "dgn"])
    text = page.read_text()
    assert "| dqn " not in text
    assert "old" not in text and "| dgn | no_guide | 3 | 520.0 ± 49.7 | **-200.0 ± " in text
    assert "| variant | seed 0 | seed 1 | seed 2 |" in text   # the per-seed table, same rows
    assert ("| dgn [base] | 700 / 70.0 | 720 / 70.0 | 740 / 70.0 |\n| dgn [no_guide] | 500 / 70.0 |"
            in text)
    assert (tmp_path / "out" / "attribution.csv").read_text().startswith("algo,recipe,seeds")
    assert (tmp_path / "out" / "attribution.png").stat().st_size > 0
    with pytest.raises(SystemExit):
        report_main([str(main), "--against", "seeds=3"])
    assert "--against must be recipe=NAME or algo=NAME" in capsys.readouterr().err
    (tmp_path / "empty").mkdir()
    with pytest.raises(SystemExit):
        report_main([str(tmp_path / "empty"), "--against", "recipe=base"])
    assert "no evaluated runs with a recipe=base reference" in capsys.readouterr().err

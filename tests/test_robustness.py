"""Robustness maps (ergn_rl/evaluation/robustness.py, scripts/robustness.sh): the grid, the
aggregation and the degradation on hand-made summaries, the figures and tables, and a tiny
end-to-end run of the script."""

from __future__ import annotations

import json
import math
import os
import subprocess
from pathlib import Path

import pytest

from ergn_rl.evaluation import robustness as rb
from ergn_rl.evaluation.stats import mean_ci, t_critical
from tests.conftest import TINY, run_cli

ROOT = Path(__file__).resolve().parents[1]
BASE, FAULT, LINK = "f0_l0_q0", "f0.02_l0_q0", "f0_l0.5_q0"


def _summary(cells: float, std: float = 10.0, episodes: int = 100, **extra) -> dict:
    out = {"episodes": episodes, "coverage_final_mean": cells, "coverage_final_std": std,
           "coverage_final_ci95": t_critical(episodes - 1) * std / math.sqrt(episodes),
           "repaired_mean": 70.0, "repaired_ci95": 1.0, "healthy_100_mean": 8.0,
           "healthy_100_ci95": 0.2}
    out.update(extra)
    return out


def _write(root: Path, method: str, run: str, cond: str, summary: dict) -> None:
    path = root / "evals" / method / run / cond
    path.mkdir(parents=True)
    (path / "summary.json").write_text(json.dumps(summary))


@pytest.fixture
def evals_dir(tmp_path):
    """dgn: three seeds on three conditions; frontier: one evaluation each."""
    for seed, (base, fault, link) in enumerate([(700, 650, 600), (720, 660, 640),
                                                (740, 700, 620)]):
        _write(tmp_path, "dgn", f"x_dgn_default_s{seed}", BASE, _summary(base))
        _write(tmp_path, "dgn", f"x_dgn_default_s{seed}", FAULT,
               _summary(fault, breakdowns_mean=3.0 + seed, breakdowns_ci95=0.5))
        _write(tmp_path, "dgn", f"x_dgn_default_s{seed}", LINK, _summary(link))
    _write(tmp_path, "frontier", "eval", BASE, _summary(880, std=20, episodes=50))
    _write(tmp_path, "frontier", "eval", FAULT,
           _summary(800, std=30, episodes=50, breakdowns_mean=4.0, breakdowns_ci95=0.4))
    _write(tmp_path, "frontier", "eval", LINK, _summary(870, std=10, episodes=50))
    return tmp_path


def test_condition_names_round_trip_and_the_grid():
    cond = {"fault_rate": 0.005, "link_drop": 0.25, "loss_prob": 0.5}
    assert rb.condition_name(cond) == "f0.005_l0.25_q0.5"
    assert rb.parse_condition("f0.005_l0.25_q0.5") == cond
    assert rb.condition_name({}) == BASE
    conditions = rb.grid()
    assert len(conditions) == 24 and conditions[0] == rb.parse_condition(BASE)
    assert conditions[1]["fault_rate"] == 0.005  # fault_rate varies fastest
    assert len({rb.condition_name(c) for c in conditions}) == 24
    assert len(rb.grid({"fault_rate": (0, 0.02), "link_drop": (0,), "loss_prob": (0,)})) == 2


def test_aggregate_by_hand(evals_dir):
    rows = {(r["method"], r["condition"]): r for r in rb.aggregate(rb.load_evaluations(evals_dir))}
    assert [m for m, c in rows if c == BASE] == ["dgn", "frontier"]
    dgn = rows["dgn", FAULT]
    s = mean_ci([650, 660, 700])
    assert dgn["runs"] == 3 and dgn["coverage_final_mean"] == pytest.approx(s["mean"])
    assert dgn["coverage_final_ci95"] == pytest.approx(s["ci95"])
    assert dgn["breakdowns_mean"] == pytest.approx(4.0)  # seeds 3, 4, 5
    assert dgn["lost_mean"] == 0.0  # loss_prob 0: the process is off
    assert rows["dgn", BASE]["breakdowns_mean"] == 0.0
    one = rows["frontier", FAULT]  # one policy: its own per-episode interval
    assert one["runs"] == 1 and one["coverage_final_mean"] == 800
    assert one["coverage_final_ci95"] == pytest.approx(t_critical(49) * 30 / math.sqrt(50))


def test_degradation_by_hand(evals_dir):
    drops = {(r["method"], r["fault"]): r for r in rb.degradation(rb.load_evaluations(evals_dir))}
    assert set(drops) == {("dgn", "fault_rate"), ("dgn", "link_drop"),
                          ("frontier", "fault_rate"), ("frontier", "link_drop")}
    d = drops["dgn", "fault_rate"]  # paired over seeds: 50, 60, 40
    assert d["value"] == 0.02 and d["runs"] == 3 and d["base"] == pytest.approx(720)
    assert d["drop"] == pytest.approx(50) and d["drop_ci95"] == pytest.approx(
        mean_ci([50, 60, 40])["ci95"])
    assert d["drop_pct"] == pytest.approx(100 * 50 / 720)
    f = drops["frontier", "fault_rate"]  # one run: Welch over the episodes
    va, vb = 20 ** 2 / 50, 30 ** 2 / 50
    df = (va + vb) ** 2 / (va ** 2 / 49 + vb ** 2 / 49)
    assert f["drop"] == 80 and f["drop_ci95"] == pytest.approx(
        t_critical(math.floor(df)) * math.sqrt(va + vb))
    table = rb.degradation_table(list(drops.values()))
    assert "| dgn | 3 | 720.0 | 50.0 ±" in table
    assert "link_drop 0.5: frontier (10.0 ±" in table  # the smallest drop under broken links
    hover = {**d, "method": "ippo", "base": 150.0, "drop": 0.0, "drop_pct": 0.0}
    table = rb.degradation_table([*drops.values(), hover])  # explores under half of 800: left out
    assert "| ippo | 3 | 150.0 | 0.0" in table and "fault_rate 0.02: ippo" not in table
    assert "fault_rate 0.02: dgn (50.0 ±" in table


def test_report_files_tables_and_injection(evals_dir, tmp_path):
    doc = tmp_path / "results.md"
    doc.write_text("# R\n\n<!-- robustness:start -->\nold\n<!-- robustness:end -->\ntail\n")
    out = tmp_path / "results" / "robustness"
    rb.main([str(evals_dir), "--out", str(out), "--inject", str(doc)])
    for name in ("robustness.csv", "degradation.csv", "robustness.md", "heatmap.png",
                 "lines.png"):
        assert (out / name).stat().st_size > 0, name
    assert (out / "heatmap.png").read_bytes()[:4] == b"\x89PNG"
    text = doc.read_text()
    assert "old" not in text and text.endswith("<!-- robustness:end -->\ntail\n")
    assert "](results/robustness/heatmap.png)" in text
    assert "| 0.02 | 0 | 0 | 670 ± " in text  # the cells table: dgn's mean over seeds
    md = (out / "robustness.md").read_text()
    assert "](heatmap.png)" in md and "## Every metric" in md
    assert md.count("\n| dgn | ") == 4  # 3 conditions + its degradation row


def test_plan_lists_only_missing_evaluations(evals_dir, tmp_path):
    run = tmp_path / "runs" / "7_ergn_lstm_guide_margin_s3"
    run.mkdir(parents=True)
    (run / "config.yaml").write_text("recipe_name: guide_margin\nalgo:\n  name: ergn_lstm\n")
    conds = rb.grid({"fault_rate": (0, 0.02), "link_drop": (0,), "loss_prob": (0,)})
    lines = rb.plan(evals_dir, [run / "policy.pt"], ["frontier", "random"], conds)
    assert len(lines) == 4  # frontier has both; the policy and random have neither
    first = lines[0].split()
    assert first[0].endswith("evals/ergn_lstm-guide_margin/7_ergn_lstm_guide_margin_s3/f0_l0_q0")
    assert first[1:] == [f"checkpoint={run / 'policy.pt'}", "env.fault_rate=0",
                         "env.link_drop=0", "env.loss_prob=0"]
    assert rb.method_label("ergn_lstm-guide_margin") == "ergn_lstm [guide_margin]"


def test_script_end_to_end_tiny(tmp_path):
    """One scripted method, 2 conditions, 4 episodes on env=small; a rerun would skip both."""
    env = {**os.environ, "POLICIES": "", "SCRIPTED": "random", "FAULT_RATES": "0 0.02",
           "LINK_DROPS": "0", "LOSS_PROBS": "0", "EPISODES": "4", "EXTRA": "env=small",
           "OUT": str(tmp_path / "rob"), "INJECT": "", "TMPDIR": str(tmp_path)}
    proc = subprocess.run(["bash", "scripts/robustness.sh"], cwd=ROOT, env=env,
                          capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stdout + proc.stderr
    assert "2 evaluations to run" in proc.stdout
    for cond in (BASE, FAULT):
        summary = json.loads((tmp_path / "rob/evals/random/eval" / cond / "summary.json")
                             .read_text())
        assert summary["episodes"] == 4 and summary["cells"] == 64  # env=small: 8 x 8
        assert ("breakdowns_mean" in summary) == (cond == FAULT)
    assert sorted(p.name for p in (tmp_path / "rob/evals/random/eval" / BASE).iterdir()) == [
        "summary.json"]
    assert (tmp_path / "rob/heatmap.png").exists() and (tmp_path / "rob/lines.png").exists()
    conds = rb.grid({"fault_rate": (0, 0.02), "link_drop": (0,), "loss_prob": (0,)})
    assert rb.plan(tmp_path / "rob", [], ["random"], conds) == []  # a rerun skips both


def test_evaluations_in_one_process_write_the_commands_bytes(tmp_path):
    """``python -m ergn_rl.evaluation.command PLAN``: several evaluations in one process (an
    ERGN-LSTM checkpoint on two fault conditions, then a scripted baseline) write the same
    summary.json bytes as one ``python -m ergn_rl.evaluate`` per evaluation, whatever ran
    before them in the process."""
    run = tmp_path / "run"
    tiny = [o for o in TINY if not o.startswith(("loop.total_frames", "eval.episodes",
                                                  "loop.checkpoint_every"))]
    run_cli("ergn_rl.train", ["algo=ergn_lstm", *tiny, "loop.total_frames=800",
                              "loop.checkpoint_every=0", "eval.episodes=0",
                              f"hydra.run.dir={run}"])
    common = ["episodes=3", "seed=5", "gif=false"]
    sources = {"fault": [f"checkpoint={run}", "env.fault_rate=0.05", "env.loss_prob=0.5"],
               "links": [f"checkpoint={run}", "env.link_drop=0.5"],
               "scripted": ["algo=local_frontier", "env=small", "env.link_drop=0.5"]}
    plan = tmp_path / "plan"
    plan.write_text("".join(" ".join([str(tmp_path / "one" / k), *a, *common]) + "\n"
                            for k, a in sources.items()))
    proc = run_cli("ergn_rl.evaluation.command", [str(plan)])
    assert proc.stdout.count("done ") == 3
    for name in ("links", "scripted"):  # the second and third of the process
        cli = tmp_path / "cli" / name
        run_cli("ergn_rl.evaluate", [*sources[name], *common, f"out_dir={cli}",
                                     f"hydra.run.dir={cli}"])
        kept = tmp_path / "one" / name
        assert sorted(p.name for p in kept.iterdir()) == ["summary.json"]
        assert (kept / "summary.json").read_bytes() == (cli / "summary.json").read_bytes()
    again = run_cli("ergn_rl.evaluation.command", [str(plan)])
    assert "done" not in again.stdout  # every folder has its summary: nothing runs

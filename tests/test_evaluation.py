"""Statistics, scripted baselines and the evaluation rollout."""

from __future__ import annotations

import math

import pytest
import torch

from ergn_rl.evaluation import evaluate_policy, fault_stats, mean_ci, t_critical
from ergn_rl.policies.scripted import FrontierExplorer, RandomPolicy, move_towards

SMALL = dict(size=8, uavs=3, max_steps=50)


def test_t_critical_matches_tables():
    assert t_critical(2) == pytest.approx(4.303)
    assert t_critical(99) == pytest.approx(1.984, abs=2e-3)
    assert t_critical(10**6) == pytest.approx(1.960, abs=1e-3)


def test_mean_ci_by_hand():
    s = mean_ci([1.0, 2.0, 3.0])
    assert s["mean"] == 2.0 and s["std"] == 1.0
    assert s["ci95"] == pytest.approx(4.303 / math.sqrt(3))
    assert mean_ci([5.0])["std"] == 0.0 and mean_ci([])["n"] == 0


def test_move_towards_takes_the_longer_axis_first():
    pos = torch.tensor([[0, 0], [0, 0], [3, 3], [2, 2], [5, 1]])
    tgt = torch.tensor([[2, 1], [0, 3], [3, 0], [2, 2], [1, 1]])
    assert move_towards(pos, tgt).tolist() == [3, 0, 1, 4, 2]


def test_frontier_beats_random_and_rescues():
    frontier = evaluate_policy(FrontierExplorer(), SMALL, episodes=16, seed=1)
    random = evaluate_policy(RandomPolicy(seed=0), SMALL, episodes=16, seed=1)
    assert frontier.coverage_at(50).mean() > random.coverage_at(50).mean() + 10
    assert frontier.coverage_curve[:, -1].max() == 64


def test_frontier_sends_the_nearest_healthy_uav_to_a_faulty_one():
    from tensordict import TensorDict

    explored = torch.ones(1, 8, 8, dtype=torch.bool)
    explored[0, 7, 7] = False
    td = TensorDict({"agents": TensorDict({
        "position": torch.tensor([[[0, 0], [3, 0], [7, 0]]]),
        "status": torch.tensor([[False, True, True]])}, [1, 3]), "explored": explored}, [1])
    action = FrontierExplorer()(td)["agents", "action"]
    assert action.tolist() == [[4, 2, 0]]  # faulty hovers; UAV 1 flies left; UAV 2 explores


def test_evaluation_curve_is_monotone_and_bounded():
    res = evaluate_policy(RandomPolicy(seed=0), SMALL, episodes=5, seed=0)
    curve = res.coverage_curve
    assert curve.shape == (5, 51)
    assert (curve[:, 1:] >= curve[:, :-1]).all() and (curve <= 64).all()
    assert (curve[:, 1:] - curve[:, :-1] <= 3).all()  # at most N new cells per step
    s = res.summary()
    assert s["episodes"] == 5 and 0 <= s["full_fraction"] <= 1


def test_healthy_curve_counts_the_uavs_alive_after_each_step():
    from tensordict.nn import TensorDictModule

    hover = TensorDictModule(lambda s: torch.full(s.shape, 4), [("agents", "status")],
                             [("agents", "action")])
    # every UAV starts with energy 3 and hovers: alive at reset and after steps 1-2, dry at 3
    # (they run dry together, so none is a rescuer: rescuers must be healthy after spending)
    result = evaluate_policy(hover, dict(SMALL, max_steps=10, energy_init=[3, 3]), episodes=2,
                             seed=0)
    assert result.healthy_curve.shape == (2, 11)
    assert result.healthy_curve[0].tolist() == [3, 3, 3, 0] + [0] * 7
    s = result.summary()
    assert s["healthy_final_mean"] == 0.0 and s["faults_mean"] == 3.0


def test_fault_diagnostic_counts_waits_and_distances_by_hand():
    # UAV 0 runs dry at step 2 and is repaired at step 4 (wait 2; UAV 1, healthy, 5 cells away);
    # UAV 1 runs dry at step 3 and never recovers (UAV 0 is faulty then: no helper at all)
    status = torch.tensor([[[True, True], [True, True], [False, True], [False, False],
                            [True, False]]])
    pos = torch.tensor([[0.0, 0.0], [3.0, 4.0]]).expand(1, 5, 2, 2)
    stats = fault_stats(pos, status)
    assert stats["visible faults"] == 2 and stats["never repaired"] == 1
    assert stats["wait"].tolist() == [2.0]
    assert stats["nearest"].tolist() == [5.0, float("inf")]
    assert stats["healthy"].tolist() == [2.0, 2.0, 1.0, 0.0, 1.0]


def test_printed_table_shows_the_fault_rows_only_where_measured():
    from ergn_rl.evaluation.outputs import format_table

    base = {k: 1.0 for k in ("coverage_final", "coverage_100", "full_step", "repaired", "faults",
                             "healthy_100", "healthy_final", "episode_return")}
    summary = {f"{k}_{s}": v for k, v in base.items() for s in ("mean", "std", "ci95")}
    summary.update(full_fraction=0.0, episodes=4)
    assert "lost UAVs" not in format_table(summary)
    summary.update({f"lost_{s}": 2.5 for s in ("mean", "std", "ci95")})
    line = next(x for x in format_table(summary).splitlines() if x.startswith("lost UAVs"))
    assert line.split()[-3:] == ["2.50", "2.50", "2.50"]
    assert "random breakdowns" not in format_table(summary)

"""scripts/mask_grid.py and the graphs it reads (scripts/rescue_group_hops.py): the scenario grid,
the emitted adjacency against the one rebuilt from positions, every link down, a tiny grid."""

from __future__ import annotations

import importlib
from pathlib import Path

import pytest
import torch

from ergn_rl.envs.keys import ADJACENCY
from ergn_rl.evaluation import rollout
from ergn_rl.modules import plain_mask, rescue_mask

ROOT = Path(__file__).resolve().parents[1]
TINY = {"uavs": 4, "size": 8, "density": "paper", "comm_range": 4.0}


@pytest.fixture(scope="module")
def grid():
    """``scripts/mask_grid.py`` (its sibling scripts imported with it); ``grid.hops`` is
    ``scripts/rescue_group_hops.py``."""
    with pytest.MonkeyPatch.context() as mp:
        mp.syspath_prepend(str(ROOT / "scripts"))
        module = importlib.import_module("mask_grid")
        module.hops = importlib.import_module("rescue_group_hops")
    return module


def _graphs(grid, faults: str, policy: str = "frontier", episodes: int = 4, **extra):
    """Live-step graphs (as the env emitted them), statuses and positions of a tiny scenario
    with ``faults``, and its ``comm_d2``."""
    fields = {k: v for k, v in TINY.items() if k != "density"}
    torch.manual_seed(0)
    net, env = grid.load(policy, episodes, 0, max_steps=20, **fields,
                         **grid.fault_fields(faults), **extra)
    traj, _ = rollout(net, env, keys=(ADJACENCY,))
    live = grid.hops.live_columns(traj.get("coverage"), TINY["size"] ** 2)
    return (traj.get("adjacency")[live], traj.get("status")[live], traj.get("position")[live],
            env.base_env.config.comm_d2)


def test_scenario_grid_keeps_and_doubles_the_density(grid):
    rows = grid.scenarios()
    assert len(rows) == 3 * 2 * 3 * 4
    sizes = {(r["uavs"], r["density"]): r["size"] for r in rows}
    assert sizes == {(10, "paper"): 30, (10, "double"): 21, (20, "paper"): 42,
                     (20, "double"): 30, (40, "paper"): 60, (40, "double"): 42}
    assert {r["faults"] for r in rows} == set(grid.FAULTS)
    assert grid.fault_fields("none") == {}
    assert grid.fault_fields("fault_rate=0.02,link_drop=0.5") == {"fault_rate": 0.02,
                                                                 "link_drop": 0.5}


def test_emitted_adjacency_is_the_rebuilt_one_without_faults_and_a_subset_with(grid):
    hops = grid.hops
    adjacency, status, position, d2 = _graphs(grid, "none")
    assert adjacency.shape[0] > 0 and torch.equal(adjacency, hops.adjacency_from(position, d2))
    dropped, _, position, d2 = _graphs(grid, "link_drop=0.5,loss_prob=0.5")
    in_range = hops.adjacency_from(position, d2)
    assert not (dropped & ~in_range).any() and (in_range & ~dropped).any()
    assert torch.equal(dropped, dropped.transpose(-1, -2))


def test_every_link_down_leaves_self_only_rows_in_both_masks(grid):
    """link_drop=1 (batteries of 2-5 steps, so faulty UAVs exist): the env's adjacency is
    empty, so every rescue group is one faulty UAV and both masks are the identity."""
    adjacency, status, _, _ = _graphs(grid, "link_drop=1", energy_init=[2, 5])
    assert not adjacency.any() and (~status).any()
    eye = torch.eye(TINY["uavs"], dtype=torch.bool).expand_as(adjacency)
    assert torch.equal(plain_mask(adjacency), eye)
    assert torch.equal(rescue_mask(adjacency, status), eye)
    stats = grid.measure("frontier", {**TINY, "faults": "link_drop=1"}, 4, 0, max_steps=20)
    assert stats["rows"] == 0.0 and stats["steps"] == 0.0
    assert stats["links"] == 1.0 and stats["links_ergn"] == 1.0


def test_measure_is_deterministic(grid):
    a = grid.measure("local_frontier", {**TINY, "faults": "fault_rate=0.02"}, 4, 3, 20)
    b = grid.measure("local_frontier", {**TINY, "faults": "fault_rate=0.02"}, 4, 3, 20)
    assert a == b and 0.0 <= a["rows"] <= 1.0 and a["uav_steps"] > 0


def test_tiny_grid_writes_the_table_and_picks_two_regimes(grid, tmp_path, capsys):
    doc = tmp_path / "results.md"
    doc.write_text("<!-- mask_grid:start -->\n<!-- mask_grid:end -->\n")
    rows = grid.main(["--uavs", "10", "--comm-ranges", "2", "8", "--faults", "none",
                      "link_drop=0.5", "--densities", "double", "--episodes", "2",
                      "--max-steps", "20", "--out", str(tmp_path / "mg"), "--inject", str(doc)])
    assert len(rows) == 2 * 2 * 2 and {r["size"] for r in rows} == {21}
    csv_lines = (tmp_path / "mg/mask_grid.csv").read_text().splitlines()
    assert len(csv_lines) == 1 + 8 and csv_lines[0].startswith("uavs,size,density")
    table = doc.read_text()
    assert "| 10 | 21 | double | 8 | link_drop=0.5 |" in table
    assert table.count("frontier: rows %") == 2  # frontier and local_frontier columns
    top = [line for line in capsys.readouterr().out.splitlines() if line.startswith("top")]
    best = grid.top_regimes(rows)
    assert len(top) == 2 and best[0][1] >= best[1][1]
    assert (tmp_path / "mg/mask_grid.md").read_text().count("\n| 10 |") == 4

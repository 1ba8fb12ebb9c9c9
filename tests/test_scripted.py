"""The scripted policies: the fast frontier explorer takes the reference's decisions, and the
guided epsilon-greedy asks the guide only for the UAVs that use it."""

from __future__ import annotations

import pytest
import torch
from hypothesis import given, settings
from hypothesis import strategies as st
from tensordict import TensorDict
from torchrl.envs.utils import ExplorationType, set_exploration_type, step_mdp

from ergn_rl.envs import UAVExplorationEnv
from ergn_rl.policies import grid
from ergn_rl.policies.frontier import FrontierExplorer, ReferenceFrontierExplorer
from ergn_rl.policies.grid import GUIDE_MASK, l1_transform, nearest_distance
from ergn_rl.training.exploration import GuidedEGreedy

ACTION = ("agents", "action")
PROPERTY = settings(derandomize=True, deadline=None, max_examples=150)


def state(pos, status, explored) -> TensorDict:
    """A tensordict of the keys the frontier explorers read (batch ``[W]``)."""
    w, n = status.shape
    agents = TensorDict({"position": pos, "status": status}, [w, n])
    return TensorDict({"agents": agents, "explored": explored}, [w])


@st.composite
def states(draw):
    """Small random worlds: UAVs often share cells or sit at equal distances (ties), maps from
    empty to full, any mix of healthy and faulty UAVs."""
    size, n, w = draw(st.integers(1, 9)), draw(st.integers(1, 7)), draw(st.integers(1, 3))
    seed = draw(st.integers(0, 2 ** 31 - 1))
    gen = torch.Generator().manual_seed(seed)
    spread = draw(st.sampled_from([1, 2, size]))  # 1-2: clustered, co-located UAVs
    pos = torch.randint(0, max(1, min(spread, size)), (w, n, 2), generator=gen)
    status = torch.rand(w, n, generator=gen) < draw(st.sampled_from([0.0, 0.5, 0.9, 1.0]))
    explored = torch.rand(w, size, size, generator=gen) < draw(st.floats(0.0, 1.0))
    return state(pos, status, explored)


def actions(policy, td):
    return policy(td.clone()).get(ACTION)


@PROPERTY
@given(states())
def test_frontier_takes_the_reference_decisions(td):
    assert torch.equal(actions(FrontierExplorer(), td), actions(ReferenceFrontierExplorer(), td))


@PROPERTY
@given(states(), st.integers(0, 2 ** 31 - 1))
def test_masked_frontier_decides_the_masked_uavs_only(td, seed):
    mask = torch.rand(td["agents", "status"].shape, generator=torch.Generator().manual_seed(seed))
    mask = mask < 0.5
    full = actions(FrontierExplorer(), td)
    td.set(GUIDE_MASK, mask)
    assert torch.equal(actions(FrontierExplorer(), td), torch.where(mask, full, 4))


def test_frontier_blocks_of_worlds_give_the_same_decisions(monkeypatch):
    gen = torch.Generator().manual_seed(3)
    td = state(torch.randint(0, 11, (7, 6, 2), generator=gen), torch.rand(7, 6, generator=gen)
               < 0.8, torch.rand(7, 11, 11, generator=gen) < 0.7)
    whole = actions(FrontierExplorer(), td)
    monkeypatch.setattr(grid, "BLOCK_CELLS", 2 * 11 * 11)  # blocks of 2 worlds
    assert torch.equal(actions(FrontierExplorer(), td), whole)
    assert torch.equal(whole, actions(ReferenceFrontierExplorer(), td))


@pytest.mark.parametrize("size, uavs", [(12, 6), (9, 14), (16, 3)])
def test_frontier_rollouts_match_the_reference_at_every_step(size, uavs):
    env = UAVExplorationEnv(size=size, uavs=uavs, max_steps=60, energy_init=(3, 12),
                            rescue_energy=8, batch_size=[4], seed=size)
    td, new, ref = env.reset(), FrontierExplorer(), ReferenceFrontierExplorer()
    faults = 0
    for _ in range(60):
        expected = actions(ref, td)
        td = new(td)
        assert torch.equal(td.get(ACTION), expected)
        td = step_mdp(env.step(td))
        faults += int((~td["agents", "status"]).sum())
    assert faults > 0  # the rollouts exercise the rescue claims


def test_frontier_hand_worked_voronoi_and_rescue():
    # 8 x 8, only (0, 0) and (0, 7) unexplored; UAVs at (0, 1), (0, 6), (0, 3). UAV 0 owns
    # (0, 0), UAV 1 owns (0, 7), UAV 2 owns neither and takes the nearest, (0, 0). Once UAV 2 is
    # faulty, UAV 0 claims it (gap 2 < 3) and turns to it; UAV 2 hovers
    explored = torch.ones(1, 8, 8, dtype=torch.bool)
    explored[0, 0, [0, 7]] = False
    pos = torch.tensor([[[0, 1], [0, 6], [0, 3]]])
    healthy = torch.tensor([[True, True, True]])
    assert actions(FrontierExplorer(), state(pos, healthy, explored)).tolist() == [[1, 0, 1]]
    healthy[0, 2] = False
    assert actions(FrontierExplorer(), state(pos, healthy, explored)).tolist() == [[0, 0, 4]]


def brute_transform(g, slope):
    size = g.shape[-1]
    xs, ys = torch.meshgrid(torch.arange(size), torch.arange(size), indexing="ij")
    cells = torch.stack([xs.reshape(-1), ys.reshape(-1)], -1)
    dist = (cells[:, None] - cells[None]).abs().sum(-1)  # [q, c]
    return (g.reshape(g.shape[0], 1, -1) + slope * dist[None]).amin(-1).view_as(g)


@PROPERTY
@given(st.integers(1, 7), st.integers(1, 50), st.integers(0, 2 ** 31 - 1))
def test_l1_transform_is_the_brute_force_min_plus(size, slope, seed):
    g = torch.randint(-500, 500, (2, size, size), generator=torch.Generator().manual_seed(seed))
    expected = brute_transform(g, slope)
    assert torch.equal(l1_transform(g, slope), expected.transpose(1, 2))
    pos = torch.randint(0, size, (2, 3, 2), generator=torch.Generator().manual_seed(seed))
    present = torch.tensor([[True, False, True], [False, True, False]])
    seeds = torch.full((2, size, size), 10 ** 6)
    for w in range(2):
        for i in range(3):
            if present[w, i]:
                seeds[w, pos[w, i, 0], pos[w, i, 1]] = 0
    assert torch.equal(nearest_distance(pos, present, size).long(), brute_transform(seeds, 1))


# --------------------------------------------------------------------------- GuidedEGreedy


class Forbidden(FrontierExplorer):
    def forward(self, td):
        raise AssertionError("the guide was called")


def old_guided(td, eps, uniform, seed):
    """GuidedEGreedy as it was before the mask (guide on every UAV, then the three draws)."""
    torch.manual_seed(seed)
    action = td.get(ACTION)
    guided = ReferenceFrontierExplorer()(td.clone()).get(ACTION)
    random = torch.randint(5, action.shape)
    explore = torch.rand(action.shape) < eps
    use_random = torch.rand(action.shape) < uniform
    return torch.where(explore, torch.where(use_random, random, guided), action)


@pytest.mark.parametrize("eps, uniform", [(1.0, 0.0), (0.3, 0.3), (0.05, 0.3)])
def test_guided_egreedy_takes_the_same_actions_as_before_the_mask(eps, uniform):
    env = UAVExplorationEnv(size=10, uavs=8, energy_init=(2, 9), batch_size=[6], seed=1)
    td = env.reset()
    guided = GuidedEGreedy(FrontierExplorer(), eps_init=eps, uniform=uniform)
    for t in range(30):
        td.set(ACTION, torch.randint(5, td["agents", "status"].shape))
        expected = old_guided(td, eps, uniform, seed=t)
        torch.manual_seed(t)
        td = guided(td)
        assert torch.equal(td.get(ACTION), expected)
        td = step_mdp(env.step(td))


def test_guided_egreedy_skips_the_guide_when_nobody_explores():
    td = state(torch.zeros(2, 3, 2, dtype=torch.long), torch.ones(2, 3, dtype=torch.bool),
               torch.zeros(2, 4, 4, dtype=torch.bool))
    td.set(ACTION, torch.ones(2, 3, dtype=torch.long))
    assert GuidedEGreedy(Forbidden(), eps_init=0.0)(td.clone())[ACTION].eq(1).all()
    assert GuidedEGreedy(Forbidden(), eps_init=1.0, uniform=1.0)(td.clone())[ACTION].lt(5).all()
    with set_exploration_type(ExplorationType.DETERMINISTIC):
        out = GuidedEGreedy(Forbidden(), eps_init=1.0, uniform=0.0)(td.clone())
        assert out[ACTION].eq(1).all()

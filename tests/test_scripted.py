"""The scripted policies: the fast frontier explorer takes the reference's decisions, the guided
epsilon-greedy asks the guide only for the UAVs that use it, and local_frontier acts only on
what each UAV can know."""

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
from ergn_rl.policies.local_frontier import CLOCK as LF_CLOCK
from ergn_rl.policies.local_frontier import MAP as LF_MAP
from ergn_rl.policies.local_frontier import SEEN as LF_SEEN
from ergn_rl.policies.local_frontier import LocalFrontierExplorer
from ergn_rl.policies.scripted import SCRIPTED, make_scripted_policy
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


# --------------------------------------------------------------------------- registry


def test_registry_and_factory():
    assert set(SCRIPTED) == {"random", "frontier", "local_frontier"}
    env = UAVExplorationEnv(size=7, uavs=3, comm_range=2.5, explore_radius=1)
    local = make_scripted_policy("local_frontier", env)
    assert (local.size, local.comm_d2, local.explore_radius) == (7, 6, 1)
    assert isinstance(make_scripted_policy("frontier"), FrontierExplorer)
    with pytest.raises(ValueError, match="local_frontier"):
        make_scripted_policy("nope")


# --------------------------------------------------------------------------- local_frontier


def local_step(policy, positions, healthy, comm_d2, last=None):
    """One hand-made step of one world: positions ``[[x, y], ...]``, health flags; carries the
    memory of ``last`` (the previous output) or starts afresh."""
    pos, status = torch.tensor([positions]), torch.tensor([healthy])
    gap = pos[:, :, None] - pos[:, None]
    adjacency = ((gap * gap).sum(-1) <= comm_d2) & ~torch.eye(len(healthy), dtype=torch.bool)
    td = state(pos, status, torch.zeros(1, policy.size, policy.size, dtype=torch.bool))
    td.set(("agents", "adjacency"), adjacency)
    td.set("is_init", torch.tensor([[last is None]]))
    if last is not None:
        td.update(last.select(LF_MAP, LF_SEEN, LF_CLOCK))
    return policy(td)


def test_local_frontier_acts_on_a_cell_only_once_it_is_shared():
    # comm range 0: UAVs hear each other only on one cell. A (0) at (0, 2), B (1) at (1, 1).
    # A's nearest cells are (0, 1), (0, 3), (1, 2) (index 1, 3, 7): it heads for (0, 1), and
    # still does after B explored (0, 1) out of its hearing (the frontier baseline would turn
    # to (0, 3)); once B stands on A's cell and shares its map, A heads for (0, 3)
    local = LocalFrontierExplorer(size=5, comm_d2=0)
    td = local_step(local, [[0, 2], [1, 1]], [True, True], 0)
    assert td[ACTION][0, 0] == 1  # backward (y - 1), to (0, 1)
    td = local_step(local, [[0, 2], [0, 1]], [True, True], 0, td)
    assert td[ACTION][0, 0] == 1  # B explored (0, 1), A cannot know it
    explored = torch.zeros(1, 5, 5, dtype=torch.bool)
    explored[0, [0, 1, 0], [2, 1, 1]] = True
    truth = state(td["agents", "position"], td["agents", "status"], explored)
    assert actions(FrontierExplorer(), truth)[0, 0] == 0  # with the true map: forward
    td = local_step(local, [[0, 2], [0, 2]], [True, True], 0, td)
    assert td[ACTION][0, 0] == 0  # forward (y + 1), to (0, 3)


def test_local_frontier_acts_on_a_fault_only_once_it_is_shared():
    # comm range 1. F (2) is faulty at (4, 0); B (1) met it at (4, 1) and leaves; A (0) at
    # (2, 0) hears neither. At t = 1 the frontier baseline sends A (gap 2, tie with B, lower
    # index) to F, but A cannot know of F: it explores (0 -> (1, 0), left). At t = 2 B is next
    # to A and shares F's record: A is nearer to F than B (2 < 3), claims it and flies right.
    # At t = 3 A is within range of (4, 0) and does not hear F there (it was rescued and has
    # left): A forgets the fault and explores again
    local = LocalFrontierExplorer(size=5, comm_d2=1)
    td = local_step(local, [[2, 0], [4, 1], [4, 0]], [True, True, False], 1)
    assert td[ACTION][0].tolist() == [2, 1, 4]  # B turns to F (backward), F hovers
    td = local_step(local, [[2, 0], [3, 1], [4, 0]], [True, True, False], 1, td)
    truth = state(td["agents", "position"], td["agents", "status"],
                  torch.zeros(1, 5, 5, dtype=torch.bool))
    assert actions(FrontierExplorer(), truth)[0, 0] == 3  # the full view sends A right, to F
    assert td[ACTION][0].tolist() == [2, 3, 4]  # A explores left, B flies right, to F
    td = local_step(local, [[2, 0], [2, 1], [4, 0]], [True, True, False], 1, td)
    assert td[ACTION][0, 0] == 3  # A learnt of F from B and claims it
    td = local_step(local, [[3, 0], [2, 1], [4, 4]], [True, True, True], 1, td)
    assert td[ACTION][0, 0] != 3 and bool((td[LF_SEEN][0, 0, 2] % 2 == 1).all())


def test_local_frontier_with_one_component_is_the_frontier_baseline():
    # a comm range spanning the map: the shared map is the true one, and so are the records
    env = UAVExplorationEnv(size=10, uavs=6, comm_range=20.0, energy_init=(3, 12),
                            rescue_energy=8, max_steps=50, batch_size=[3], seed=4)
    local, td = LocalFrontierExplorer.from_env(env), env.reset()
    for _ in range(50):
        expected = actions(FrontierExplorer(), td)
        td = local(td)
        assert torch.equal(td[ACTION], expected)
        td = step_mdp(env.step(td))


@pytest.mark.parametrize("comm_range", [1.0, 3.0, 5.0])
def test_local_frontier_window_is_exact_and_memory_resets_at_is_init(comm_range):
    from ergn_rl.training.builders import make_env

    scenario = dict(size=12, uavs=8, comm_range=comm_range, energy_init=(4, 15),
                    rescue_energy=8, max_steps=40)
    env = make_env(scenario, 4, seed=2)
    local, plain = LocalFrontierExplorer.from_env(env), LocalFrontierExplorer.from_env(env)
    plain.radius = 0  # the exact search on the shared maps only
    td = env.reset()
    for t in range(40):
        expected = plain(td.clone())[ACTION]
        td = local(td)
        assert torch.equal(td[ACTION], expected) and int(td[LF_CLOCK][0]) == t
        td = step_mdp(env.step(td))
    assert bool(td[LF_MAP].ne(0).any())
    fresh = env.reset()
    stale = fresh.clone().update(td.select(LF_MAP, LF_SEEN, LF_CLOCK))  # is_init is set
    out, clean = local(stale), local(fresh)
    assert int(out[LF_CLOCK].max()) == 0 and torch.equal(out[LF_MAP], clean[LF_MAP])
    assert torch.equal(out[ACTION], clean[ACTION]) and torch.equal(out[LF_SEEN], clean[LF_SEEN])


def test_local_frontier_between_random_and_frontier():
    from ergn_rl.evaluation import evaluate_policy
    from ergn_rl.policies.scripted import RandomPolicy

    scenario = dict(size=12, uavs=5, max_steps=60)
    env = UAVExplorationEnv(**scenario)
    cover = {name: evaluate_policy(policy, scenario, episodes=8, seed=1).coverage_at(60).mean()
             for name, policy in [("random", RandomPolicy(0)), ("frontier", FrontierExplorer()),
                                  ("local", LocalFrontierExplorer.from_env(env))]}
    assert cover["random"] + 10 < cover["local"] <= cover["frontier"] + 5


# ------------------------------------------------------------------ under the env's fault processes
LOST = ("agents", "lost")


@PROPERTY
@given(states(), st.integers(0, 2 ** 31 - 1))
def test_frontier_takes_the_reference_decisions_with_lost_uavs(td, seed):
    gen = torch.Generator().manual_seed(seed)
    status = td["agents", "status"]
    td["agents", "lost"] = ~status & (torch.rand(status.shape, generator=gen) < 0.5)
    assert torch.equal(actions(FrontierExplorer(), td), actions(ReferenceFrontierExplorer(), td))


def test_frontier_never_sends_a_rescuer_to_a_lost_uav():
    # UAV 1 (healthy, at (3, 0)) is nearest to the lost UAV 0 at (1, 0): it ignores it and
    # claims the faulty UAV 2 at (6, 0); without the lost flag it would fly left, to UAV 0
    explored = torch.ones(1, 8, 8, dtype=torch.bool)
    td = state(torch.tensor([[[1, 0], [3, 0], [6, 0]]]), torch.tensor([[False, True, False]]),
               explored)
    assert actions(FrontierExplorer(), td).tolist() == [[4, 2, 4]]
    td["agents", "lost"] = torch.tensor([[True, False, False]])
    for policy in (FrontierExplorer(), ReferenceFrontierExplorer()):
        assert actions(policy, td).tolist() == [[4, 3, 4]]
    td["agents", "lost"] = torch.tensor([[True, False, True]])  # nobody to rescue: hover
    assert actions(FrontierExplorer(), td).tolist() == [[4, 4, 4]]


def test_a_faulty_record_is_forgotten_only_over_a_link_that_is_up():
    from ergn_rl.policies.knowledge import observe, record

    # UAV 0 at (0, 0) recorded UAV 1 faulty at (0, 2) (in range 2); now it does not hear it
    pos = torch.tensor([[[0, 0], [0, 2]]])
    labels = torch.tensor([[0, 1]])  # two components: 0 does not hear 1
    seen = torch.full((1, 2, 2), -1, dtype=torch.long)
    seen[0, 0, 1] = record(torch.tensor(3), torch.tensor(2), torch.tensor(False), 25)
    args = (labels, torch.tensor([4]), pos, torch.tensor([[True, False]]), 4, 5)
    down = torch.tensor([[[False, False], [False, False]]])
    up = torch.tensor([[[False, True], [True, False]]])
    assert observe(seen.clone(), *args, link_up=down)[0, 0, 1] % 2 == 0  # still faulty
    assert observe(seen.clone(), *args, link_up=up)[0, 0, 1] % 2 == 1  # gone (rescued or lost)
    assert observe(seen.clone(), *args)[0, 0, 1] % 2 == 1  # no link draw: every link up


def test_local_frontier_merges_only_over_links_that_are_up():
    from ergn_rl.policies.knowledge import unpack_rows

    kw = dict(size=8, uavs=4, comm_range=20.0, energy_init=(30, 30), max_steps=30,
              batch_size=[2], seed=1)
    for drop, shared in ((1.0, False), (0.0, True)):
        env = UAVExplorationEnv(**kw, link_drop=drop)
        local, td = LocalFrontierExplorer.from_env(env), env.reset()
        visited = [[{tuple(p)} for p in w] for w in td["agents", "position"].tolist()]
        for _ in range(8):
            td = local(td)
            maps = unpack_rows(td[LF_MAP], 8).view(2, 4, 64)
            for w in range(2):
                for i in range(4):
                    own = {x * 8 + y for x, y in visited[w][i]}
                    known = set(maps[w, i].nonzero().flatten().tolist())
                    every = set().union(*({x * 8 + y for x, y in v} for v in visited[w]))
                    assert known == (every if shared else own)
            td = step_mdp(env.step(td))
            for w, row in enumerate(td["agents", "position"].tolist()):
                for i, p in enumerate(row):
                    visited[w][i].add(tuple(p))


@pytest.mark.parametrize("name", ["frontier", "local_frontier"])
def test_scripted_baselines_run_under_every_fault_and_skip_lost_uavs(name):
    env = UAVExplorationEnv(size=10, uavs=6, max_steps=40, energy_init=(5, 15), batch_size=[4],
                            seed=3, fault_rate=0.05, loss_prob=0.5, link_drop=0.3)
    policy, td = make_scripted_policy(name, env), env.reset()
    with set_exploration_type(ExplorationType.DETERMINISTIC):
        for _ in range(40):
            td = policy(td)
            act, ag = td[ACTION], td["agents"]
            assert (act[~ag["status"]] == 4).all()  # faulty and lost UAVs hover
            td = step_mdp(env.step(td))
    assert td["lost"].sum() > 0 and td["breakdowns"].sum() > 0


def test_evaluation_reports_lost_uavs_and_breakdowns_apart_from_battery_faults():
    from ergn_rl.evaluation import evaluate_policy

    scenario = dict(size=8, uavs=4, max_steps=30, energy_init=(5, 12), fault_rate=0.05,
                    loss_prob=0.5)
    result = evaluate_policy(FrontierExplorer(), scenario, episodes=6, seed=0)
    assert result.breakdowns is not None and result.lost is not None
    assert (result.lost <= result.faults).all() and (result.breakdowns <= result.faults).all()
    s = result.summary()
    assert s["faults_mean"] == pytest.approx(s["breakdowns_mean"] + s["battery_faults_mean"])
    assert s["breakdowns_mean"] > 0 and s["lost_mean"] > 0
    plain = evaluate_policy(FrontierExplorer(), dict(size=8, uavs=4, max_steps=30), episodes=2)
    assert plain.breakdowns is None and not any(k.startswith(("lost", "breakdowns"))
                                                for k in plain.summary())

"""The environment as a TorchRL citizen: specs, wrappers, seeding, validation, rendering; and the
tables of docs/environment.md (the rules contract) against the code."""

from __future__ import annotations

import ast
import functools
import inspect
import re
from pathlib import Path

import numpy as np
import pytest
import torch
from omegaconf import ListConfig
from tensordict import TensorDict
from torchrl.data import Categorical, Composite
from torchrl.envs import Compose, ParallelEnv, RewardSum, StepCounter, TransformedEnv
from torchrl.envs.utils import check_env_specs

from ergn_rl.envs import UAVExplorationEnv, save_gif


@pytest.mark.parametrize("batch_size", [(), (1,), (16,)])
@pytest.mark.parametrize("uavs", [1, 10])
@pytest.mark.parametrize("size", [5, 30])
def test_check_env_specs(batch_size, uavs, size):
    env = UAVExplorationEnv(size=size, uavs=uavs, batch_size=batch_size, seed=0)
    check_env_specs(env, seed=0)
    B = tuple(batch_size)
    td = env.rollout(3)
    nxt = td["next"]
    T = (3,) if not B else (*B, 3)
    assert nxt["agents", "observation"].shape == (*T, uavs, env.obs_dim)
    assert nxt["agents", "observation"].dtype == torch.float32
    assert nxt["agents", "adjacency"].shape == (*T, uavs, uavs)
    assert nxt["agents", "adjacency"].dtype == torch.bool
    assert nxt["agents", "status"].dtype == torch.bool
    assert nxt["agents", "energy"].dtype == torch.int64
    assert nxt["agents", "position"].shape == (*T, uavs, 2)
    assert nxt["agents", "position"].dtype == torch.int64
    assert nxt["agents", "reward"].shape == (*T, uavs, 1)
    assert nxt["agents", "reward"].dtype == torch.float32
    for k in ("done", "terminated", "truncated"):
        assert nxt[k].shape == (*T, 1) and nxt[k].dtype == torch.bool
    assert nxt["explored"].shape == (*T, size, size) and nxt["explored"].dtype == torch.bool
    for k in ("coverage", "repaired", "faults"):
        assert nxt[k].shape == (*T, 1) and nxt[k].dtype == torch.int64
    assert td["agents", "action"].shape == (*T, uavs)


def test_spec_structure():
    env = UAVExplorationEnv(uavs=10, batch_size=[4])
    spec = env.full_action_spec
    assert isinstance(spec, Composite) and spec.shape == (4,)
    assert spec["agents"].shape == (4, 10)
    assert isinstance(spec["agents", "action"], Categorical)
    assert spec["agents", "action"].space.n == 5 and spec["agents", "action"].shape == (4, 10)
    status = env.observation_spec["agents", "status"]
    assert isinstance(status, Categorical) and status.dtype == torch.bool
    assert set(env.done_keys) == {"done", "terminated", "truncated"}
    assert env.reward_keys == [("agents", "reward")]
    single = UAVExplorationEnv(uavs=3)
    assert single.full_action_spec["agents"].shape == (3,)
    assert env.n_agents == 10 and env.obs_dim == 59
    assert UAVExplorationEnv.observation_dim(size=30, view_radius=1) == 59
    assert UAVExplorationEnv.observation_dim(size=5, view_radius=2, uavs=3) == 2 + 6 + 25 + 34 + 4
    assert UAVExplorationEnv(size=5, view_radius=2).obs_dim == 2 + 6 + 25 + 34 + 4


def test_batch_size_forms():
    for bs in [(), [], torch.Size([]), ListConfig([])]:
        assert UAVExplorationEnv(size=5, uavs=2, batch_size=bs).batch_size == torch.Size([])
    for bs in [3, [3], (3,), torch.Size([3]), ListConfig([3])]:
        assert UAVExplorationEnv(size=5, uavs=2, batch_size=bs).batch_size == torch.Size([3])
    env = UAVExplorationEnv(size=5, uavs=2, batch_size=[2, 3])  # any ndim, flattened inside
    td = env.rollout(4)
    assert td["next", "agents", "reward"].shape == (2, 3, 4, 2, 1)
    assert env.render(world=(1, 2)).ndim == 3


def test_parallel_env():
    make = functools.partial(UAVExplorationEnv, size=8, uavs=3, batch_size=[2], max_steps=5)
    env = ParallelEnv(2, make)
    try:
        env.set_seed(0)
        td = env.rollout(7, break_when_any_done=False)
        obs_dim = UAVExplorationEnv.observation_dim(size=8)
        assert td["next", "agents", "observation"].shape == (2, 2, 7, 3, obs_dim)
        assert td["next", "agents", "reward"].shape == (2, 2, 7, 3, 1)
        # the 4 worlds differ (seeded per worker, and per world inside a worker)
        pos = td["agents", "position"][:, :, 0].reshape(4, -1)
        assert len({tuple(p.tolist()) for p in pos}) == 4
        # auto-reset after truncation at step 5
        assert td["next", "truncated"][..., 4, 0].all()
        assert (td["agents", "position"][..., 5, :, :] != td["next", "agents", "position"][
            ..., 4, :, :]).any()
    finally:
        env.close()


def test_transformed_env_step_counter_and_reward_sum():
    base = UAVExplorationEnv(size=6, uavs=3, batch_size=[4], max_steps=10, seed=0)
    env = TransformedEnv(base, Compose(
        StepCounter(10),
        RewardSum(in_keys=[("agents", "reward")], out_keys=[("agents", "episode_reward")]),
    ))
    check_env_specs(env, seed=0)
    td = env.rollout(10)
    nxt = td["next"]
    assert nxt["step_count"][:, -1].eq(10).all()
    assert nxt["truncated"][:, -1].all()
    total = nxt["agents", "reward"].sum(1)
    torch.testing.assert_close(nxt["agents", "episode_reward"][:, -1], total)


def test_given_state_through_wrappers():
    given = TensorDict({"agents": {"position": torch.tensor([[[0, 0], [0, 0]]] * 2),
                                   "energy": torch.tensor([[3, 0]] * 2)}}, [2])
    env = TransformedEnv(UAVExplorationEnv(size=5, uavs=2, batch_size=[2], seed=0),
                         StepCounter(5))
    out = env.reset(given.clone(), set_state=True)
    assert out["agents", "position"].tolist() == given["agents", "position"].tolist()
    assert out["agents", "status"].tolist() == [[True, False]] * 2
    out = env.reset(given.clone(), set_state=False)
    assert out["agents", "position"].tolist() != given["agents", "position"].tolist()
    make = functools.partial(UAVExplorationEnv, size=5, uavs=2, batch_size=[2])
    penv = ParallelEnv(2, make)
    try:
        penv.set_seed(0)
        out = penv.reset(TensorDict({"agents": {"energy": torch.tensor([[[7, 0]] * 2] * 2)}},
                                    [2, 2]), set_state=True)
        assert out["agents", "energy"].tolist() == [[[7, 0]] * 2] * 2
    finally:
        penv.close()


def test_seeding():
    def episode(seed):
        env = UAVExplorationEnv(size=8, uavs=4, batch_size=[3], seed=seed, max_steps=6)
        torch.manual_seed(123)  # the random actions
        return env.rollout(6)

    a, b, c = episode(0), episode(0), episode(1)
    assert (a == b).all()
    assert not torch.equal(a["agents", "position"], c["agents", "position"])
    p0 = a["agents", "position"][:, 0]
    assert not torch.equal(p0[0], p0[1]) and not torch.equal(p0[1], p0[2])  # worlds differ
    env = UAVExplorationEnv(size=8, uavs=4, batch_size=[3])
    env.set_seed(0)
    d = env.reset()
    assert torch.equal(d["agents", "position"], a["agents", "position"][:, 0])
    assert torch.equal(d["agents", "energy"], a["agents", "energy"][:, 0])


def test_one_hot_actions():
    env_a = UAVExplorationEnv(size=6, uavs=3, batch_size=[2], seed=4)
    env_b = UAVExplorationEnv(size=6, uavs=3, batch_size=[2], seed=4)
    ta, tb = env_a.reset(), env_b.reset()
    act = torch.tensor([[0, 3, 4], [1, 2, 2]])
    ta["agents", "action"] = act
    tb["agents", "action"] = torch.nn.functional.one_hot(act, 5)
    assert (env_a.step(ta)["next"] == env_b.step(tb)["next"]).all()


@pytest.mark.parametrize("action, match", [
    (torch.tensor([[0, 5, 1]]), "0..4"),
    (torch.tensor([[0, -1, 1]]), "0..4"),
    (torch.zeros(1, 3, 2, dtype=torch.int64), "shape"),
    (torch.tensor([[0.5, 1.0, 2.0]]), "integers"),
    (torch.tensor([[True, False, True]]), "integer"),
    (torch.tensor([[[1, 1, 0, 0, 0], [1, 0, 0, 0, 0], [0, 0, 0, 0, 1]]]), "one-hot"),
])
def test_invalid_actions(action, match):
    env = UAVExplorationEnv(size=6, uavs=3, batch_size=[1], seed=0)
    td = env.reset()
    before = (env.positions.clone(), env._s.energy.clone(), env._s.t.clone())
    td["agents", "action"] = action
    with pytest.raises(ValueError, match=match):
        env.step(td)
    assert torch.equal(before[0], env.positions) and torch.equal(before[1], env._s.energy)
    assert torch.equal(before[2], env._s.t)  # no state change


def test_integral_float_actions_are_accepted():
    env = UAVExplorationEnv(size=6, uavs=3, batch_size=[1], seed=0)
    td = env.reset()
    td["agents", "action"] = torch.tensor([[0.0, 3.0, 4.0]])
    env.step(td)


@pytest.mark.parametrize("kwargs, match", [
    (dict(size=0), "size"),
    (dict(size=2.5), "size"),
    (dict(uavs=0), "uavs"),
    (dict(size=3, uavs=10), "uavs"),
    (dict(max_steps=0), "max_steps"),
    (dict(comm_range=-1.0), "comm_range"),
    (dict(comm_range=float("nan")), "comm_range"),
    (dict(rescue_range=-0.5), "rescue_range"),
    (dict(explore_radius=-1), "explore_radius"),
    (dict(explore_radius=1.5), "explore_radius"),
    (dict(view_radius=-1), "view_radius"),
    (dict(sense_radius=0.5), "sense_radius"),
    (dict(energy_init=[]), "energy_init"),
    (dict(energy_init=[20]), "energy_init"),
    (dict(energy_init=[1, 2, 3]), "energy_init"),
    (dict(energy_init=[40, 20]), "reversed"),
    (dict(energy_init=[0, 20]), "energy_init"),
    (dict(energy_init=[20.5, 40]), "energy_init"),
    (dict(energy_init=20), "energy_init"),
    (dict(energy_cost=-1), "energy_cost"),
    (dict(energy_cost=0.5), "energy_cost"),
    (dict(rescue_energy=-1), "rescue_energy"),
    (dict(rescue_energy=2.5), "rescue_energy"),
    (dict(global_scale=0), "global_scale"),
    (dict(global_scale=-1.0), "global_scale"),
    (dict(new_cell_reward=float("inf")), "new_cell_reward"),
    (dict(barrier_penalty=-1.0), "barrier_penalty"),
    (dict(batch_size=[0]), "batch_size"),
    (dict(render_mode="human"), "render_mode"),
    (dict(frontier_sensors="false"), r"frontier_sensors must be a boolean \(true \| false\)"),
    (dict(frontier_sensors=0), "frontier_sensors"),
    (dict(near_offsets=None), r"near_offsets must be a boolean \(true \| false\)"),
    (dict(near_offsets=1), "near_offsets"),
])
def test_invalid_config(kwargs, match):
    with pytest.raises(ValueError, match=match):
        UAVExplorationEnv(**kwargs)


def test_observation_switches_accept_booleans_only():
    from ergn_rl.envs import observation_dim

    assert UAVExplorationEnv(frontier_sensors=np.bool_(False)).config.frontier_sensors is False
    assert UAVExplorationEnv(near_offsets=False).obs_dim == observation_dim(near_offsets=False)
    with pytest.raises(ValueError, match="near_offsets"):
        observation_dim(near_offsets="no")


def test_config_accepts_integral_floats_and_list_configs():
    env = UAVExplorationEnv(size=6.0, uavs=2, energy_init=ListConfig([3, 5]), energy_cost=1.0,
                            explore_radius=0.0, batch_size=ListConfig([2]))
    assert env.config.size == 6 and env.config.energy_low == 3 and env.config.energy_high == 5
    assert isinstance(env.config.energy_cost, int)


@pytest.mark.parametrize("given, match", [
    ({"position": torch.tensor([[0, 0], [5, 0]])}, "on the map"),
    ({"position": torch.tensor([[0, -1], [1, 0]])}, "on the map"),
    ({"position": torch.tensor([[0, 0]])}, "shape"),
    ({"position": torch.tensor([[0.5, 0.0], [1.0, 0.0]])}, "integers"),
    ({"energy": torch.tensor([3, -1])}, ">= 0"),
    ({"energy": torch.tensor([3.5, 1.0])}, "integers"),
    ({"energy": torch.tensor([3, 1, 1])}, "shape"),
])
def test_invalid_reset_state(given, match):
    env = UAVExplorationEnv(size=5, uavs=2, seed=0)
    with pytest.raises(ValueError, match=match):
        env.reset(TensorDict({"agents": given}, []), set_state=True)


def test_render_and_gif(tmp_path):
    env = UAVExplorationEnv(size=12, uavs=5, batch_size=[2], seed=0, energy_init=(3, 8),
                            render_mode="rgb_array")
    td = env.reset()
    frames = [env.render(world=1)]
    for _ in range(12):
        td = env.step_mdp(env.rand_step(td))
        frames.append(env.render(world=1))
    f = frames[-1]
    assert f.dtype == np.uint8 and f.ndim == 3 and f.shape[2] == 3
    assert f.shape[0] > 12 * 20 and f.shape[1] >= 12 * 20
    assert len({fr.tobytes() for fr in frames}) > 1
    assert len(np.unique(f.reshape(-1, 3), axis=0)) > 6  # map, grid, UAV colours, text
    path = save_gif(frames, tmp_path / "episode.gif", fps=4)
    import imageio.v2 as imageio

    back = imageio.mimread(path)
    assert len(back) == len(frames)
    with pytest.raises(ValueError):
        env.render(world=2)


DOC = Path(__file__).resolve().parents[1] / "docs" / "environment.md"
PAPER_YAML = Path(__file__).resolve().parents[1] / "conf" / "env" / "paper.yaml"


def doc_table_rows(first_cell: str) -> list[list[str]]:
    """The cells of every row of docs/environment.md whose first cell matches ``first_cell``."""
    rows = []
    for line in DOC.read_text().splitlines():
        cells = [c.strip() for c in line.strip().strip("|").split("|")]
        if line.startswith("|") and re.fullmatch(first_cell, cells[0]):
            rows.append(cells)
    return rows


def test_doc_parameter_defaults_match_the_code_and_paper_yaml():
    """Every constructor argument is in the parameter tables with the class default, and the
    ``paper.yaml`` column (empty: the default) is what conf/env/paper.yaml sets."""
    from omegaconf import OmegaConf

    params = inspect.signature(UAVExplorationEnv.__init__).parameters
    rows: dict = {}
    for r in doc_table_rows(r"`[a-z_]+`"):  # the first table naming a field: its parameters
        rows.setdefault(r[0].strip("`"), r)
    assert set(params) - {"self"} <= set(rows)
    paper = OmegaConf.to_container(OmegaConf.load(PAPER_YAML))
    for name, p in params.items():
        if name == "self":
            continue
        default = ast.literal_eval(rows[name][1].strip("`"))
        assert default == p.default, name
        if len(rows[name]) == 5:  # a rule or observation parameter: in paper.yaml
            col = rows[name][4].strip("`")
            want = ast.literal_eval(col) if col else default
            got = paper[name]
            assert (list(got) if isinstance(got, list) else got) == (
                list(want) if isinstance(want, tuple) else want), name


def test_doc_layout_table_matches_observation_layout():
    from ergn_rl.envs import observation_dim, observation_layout

    rows = doc_table_rows("true|false")
    assert len(rows) == 8
    for frontier, near, rb, healthy, faulty, front, beacons, dim5, dim6 in rows:
        fields = dict(frontier_sensors=frontier == "true", near_offsets=near == "true",
                      beacon_radius=int(rb))
        lay = {name: f"`{a}:{b}`" for name, a, b in observation_layout(**fields)}
        assert [lay.get(k, "-") for k in ("healthy_neighbours", "faulty_neighbours", "frontier",
                                          "beacons")] == [healthy, faulty, front, beacons]
        assert lay["patch"] == "`12:21`"
        assert observation_dim(**fields) == int(dim5)
        assert observation_dim(**fields, position_bits=6) == int(dim6)


def test_doc_first_example_runs():
    block = re.findall(r"```python\n(.*?)```", DOC.read_text(), flags=re.S)[0]
    namespace: dict = {}
    exec(compile(block, str(DOC), "exec"), namespace)  # noqa: S102
    assert namespace["env"].obs_dim == 59 and namespace["frame"].ndim == 3

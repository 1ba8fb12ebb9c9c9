"""The PettingZoo adapter: PettingZoo's own conformance tests, and value-for-value agreement with
the TorchRL environment it wraps."""

from __future__ import annotations

import numpy as np
import pytest
import torch

pytest.importorskip("pettingzoo")

from pettingzoo.test import parallel_api_test, parallel_seed_test  # noqa: E402
from torchrl.envs.utils import step_mdp  # noqa: E402

from ergn_rl.envs import UAVExplorationEnv  # noqa: E402
from ergn_rl.envs.pettingzoo import parallel_env  # noqa: E402

# small and short, with batteries low enough for faults and rescues within the episode
SMALL = dict(size=8, uavs=3, max_steps=30, energy_init=(3, 8), comm_range=3.0,
             rescue_energy=6)


def test_parallel_api():
    parallel_api_test(parallel_env(**SMALL), num_cycles=100)


def test_parallel_seed():
    parallel_seed_test(lambda: parallel_env(**SMALL), num_cycles=100)


def test_spaces_and_agents():
    env = parallel_env(**SMALL)
    assert env.possible_agents == ["uav_0", "uav_1", "uav_2"]
    for agent in env.possible_agents:
        assert env.observation_space(agent) is env.observation_space("uav_0")
        assert env.action_space(agent) is env.action_space("uav_0")
    assert env.action_space("uav_0").n == 5
    assert env.observation_space("uav_0").shape == (env.env.obs_dim,)
    with pytest.raises(KeyError):
        env.observation_space("uav_3")
    obs, infos = env.reset(seed=3)
    assert env.agents == env.possible_agents
    assert set(infos["uav_1"]) == {"status", "energy", "position", "adjacency"}
    assert infos["uav_1"]["adjacency"].shape == (3,)
    assert all(env.observation_space(a).contains(o) for a, o in obs.items())
    assert env.state_space.contains(env.state())
    assert [name for name, _, _ in env.state_layout] == ["explored", "position", "energy",
                                                         "status"]
    assert env.state().shape == env.state_space.shape == (8 * 8 + 4 * 3,)


def test_unexplored_beacon_bounds():
    """The unexplored beacon's offsets are bounded by [-1, 1] and its found flag by [0, 1];
    every observation of an episode lies in the box."""
    env = parallel_env(**SMALL, unexplored_beacon_radius=3)
    box = env.observation_space("uav_0")
    a, b = {name: (a, b) for name, a, b in env.env.observation_layout}["unexplored"]
    assert (a, b) == (box.shape[0] - 3, box.shape[0])
    assert box.low[a:b].tolist() == [-1, -1, 0] and box.high[a:b].tolist() == [1, 1, 1]
    obs, _ = env.reset(seed=1)
    while env.agents:
        assert all(box.contains(o) for o in obs.values())
        obs, *_ = env.step(dict.fromkeys(env.agents, 0))


def test_reset_seed_reproduces():
    env = parallel_env(**SMALL)
    first = env.reset(seed=7)[0]
    env.reset(seed=8)
    again = env.reset(seed=7)[0]
    assert all(np.array_equal(first[a], again[a]) for a in env.possible_agents)


def _torchrl_episode(seed: int, actions: np.ndarray) -> list[dict]:
    """Per step (reset first): observation, reward, terminated, truncated, status of the TorchRL
    env, as numpy."""
    env = UAVExplorationEnv(**SMALL, batch_size=[1], seed=seed)
    td = env.reset()
    out = [_record(td)]
    for a in actions:
        td.set(("agents", "action"), torch.as_tensor(a).view(1, -1))
        td = env.step(td)
        out.append(_record(td.get("next")))
        td = step_mdp(td)
    return out


def _record(td) -> dict:
    agents = td.get("agents")
    rec = {"observation": agents.get("observation")[0].numpy(),
           "status": agents.get("status")[0].numpy()}
    if "reward" in agents.keys():
        rec.update(reward=agents.get("reward")[0, :, 0].numpy(),
                   terminated=bool(td.get("terminated")), truncated=bool(td.get("truncated")))
    return rec


def _adapter_record(env, obs, infos, step=None) -> dict:
    agents = env.possible_agents
    rec = {"observation": np.stack([obs[a] for a in agents]),
           "status": np.array([infos[a]["status"] for a in agents])}
    if step is not None:
        rewards, terms, truncs = step
        assert len(set(terms.values())) == 1 and len(set(truncs.values())) == 1  # all together
        rec.update(reward=np.array([rewards[a] for a in agents], dtype=np.float32),
                   terminated=terms["uav_0"], truncated=truncs["uav_0"])
    return rec


def test_trajectory_equals_torchrl_env():
    """Same seed, same actions: the same trajectory, value for value, over a full episode
    (faulty UAVs stay in ``agents`` and act through it)."""
    seed = 11
    actions = np.random.default_rng(0).integers(0, 5, size=(SMALL["max_steps"], SMALL["uavs"]))
    expected = _torchrl_episode(seed, actions)
    env = parallel_env(**SMALL)
    obs, infos = env.reset(seed=seed)
    got = [_adapter_record(env, obs, infos)]
    for a in actions:
        assert env.agents == env.possible_agents
        obs, rew, term, trunc, infos = env.step(dict(zip(env.possible_agents, a.tolist())))
        got.append(_adapter_record(env, obs, infos, (rew, term, trunc)))
    assert env.agents == []
    assert len(got) == len(expected) == SMALL["max_steps"] + 1
    for t, (g, e) in enumerate(zip(got, expected)):
        assert g.keys() == e.keys(), t
        for key in g:
            np.testing.assert_array_equal(g[key], e[key], err_msg=f"{key} at step {t}")
    statuses = np.stack([e["status"] for e in expected])
    assert not statuses.all(), "the scenario should produce faults"
    assert got[-1]["truncated"] and not got[-2]["truncated"]


def test_terminates_on_full_map_and_state():
    env = parallel_env(size=2, uavs=4, max_steps=30)
    _, infos = env.reset(options={"position": [[0, 0], [0, 1], [1, 0], [1, 1]],
                                  "energy": [5, 0, 5, 5]})
    assert [infos[a]["status"] for a in env.agents] == [True, False, True, True]
    state = env.state()
    np.testing.assert_array_equal(state[:4], 1.0)  # every cell explored at reset
    np.testing.assert_array_equal(state[4:12], [0, 0, 0, 1, 1, 0, 1, 1])
    np.testing.assert_array_equal(state[12:16], [5, 0, 5, 5])
    _, _, term, trunc, _ = env.step(dict.fromkeys(env.agents, 4))
    assert all(term.values()) and not any(trunc.values())
    assert env.agents == []
    with pytest.raises(RuntimeError, match="reset"):
        env.step({})


def test_missing_action_raises():
    env = parallel_env(**SMALL)
    env.reset(seed=0)
    with pytest.raises(KeyError, match="uav_2"):
        env.step({"uav_0": 0, "uav_1": 0})


def test_render():
    env = parallel_env(render_mode="rgb_array", **SMALL)
    env.reset(seed=0)
    frame = env.render()
    assert frame.dtype == np.uint8 and frame.ndim == 3 and frame.shape[2] == 3
    with pytest.warns(UserWarning, match="render_mode"):
        assert parallel_env(**SMALL).render() is None

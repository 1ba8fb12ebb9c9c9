"""A PettingZoo ``ParallelEnv`` over one world of :class:`UAVExplorationEnv` (batch size 1).

    from ergn_rl.envs.pettingzoo import parallel_env
    env = parallel_env(size=8, uavs=3, max_steps=30)
    obs, infos = env.reset(seed=0)
    while env.agents:
        obs, rewards, terms, truncs, infos = env.step({a: 4 for a in env.agents})

A thin adapter: every rule runs in the TorchRL environment, this module only converts tensors to
numpy and dicts keyed by agent. Needs the ``pettingzoo`` extra (``pip install
ergn_rl[pettingzoo]``).

=====================  ============================================================================
item                   value
=====================  ============================================================================
agents                 ``uav_0 .. uav_{N-1}``, all of them for the whole episode, faulty ones
                       included (a faulty UAV may be rescued, and PettingZoo forbids reviving an
                       agent); ``[]`` once the episode has ended
observation            float32 ``[obs_dim]``: the env's ``("agents", "observation")`` row
action                 ``Discrete(5)``: 0 forward (y+1), 1 backward (y-1), 2 left, 3 right, 4 hover;
                       required for every agent in ``agents`` (ignored for faulty UAVs)
reward                 float: the env's per-UAV reward
terminated, truncated  the same for every agent: every cell explored / ``max_steps`` reached
info                   ``status`` (bool, True healthy), ``energy`` (int), ``position`` (int64
                       ``[2]``, ``(x, y)``), ``adjacency`` (bool ``[N]``, the adjacency row);
                       with ``loss_prob`` on also ``lost`` (bool; a lost UAV stays an agent)
state()                float32 ``[L*L + 4N]``: explored map (``x * L + y``, 0/1), positions
                       (``x0, y0, x1, y1, ..``), energies, statuses (0/1); see ``state_layout``
=====================  ============================================================================
"""

from __future__ import annotations

import numpy as np
import torch
from gymnasium import logger, spaces
from pettingzoo import ParallelEnv
from tensordict import TensorDict

from .keys import (
    ACTION,
    ADJACENCY,
    ENERGY,
    GROUP,
    LOST,
    NUM_ACTIONS,
    OBSERVATION,
    POSITION,
    REWARD,
    STATUS,
)
from .uav_env import UAVExplorationEnv

__all__ = ["UAVParallelEnv", "parallel_env"]

# observation features with known bounds (others: unbounded), (low, high) for every column of the
# feature or one value per column; see ergn_rl.envs.observation
_FEATURE_BOUNDS = {
    "energy": (0.0, np.inf),  # a reset may give more than energy_init's upper end
    "status": (0.0, 1.0),
    "x_bits": (0.0, 1.0),
    "y_bits": (0.0, 1.0),
    "patch": (-1.0, 1.0),
    "healthy_neighbours": (0.0, 1.0),
    "faulty_neighbours": (0.0, 1.0),
    "frontier": (0.0, 1.0),
    "beacons": (-1.0, 1.0),
    "unexplored": ((-1.0, -1.0, 0.0), (1.0, 1.0, 1.0)),  # per column: dx / Ru, dy / Ru, found
}


def parallel_env(render_mode: str | None = None, **scenario) -> UAVParallelEnv:
    """``UAVParallelEnv(render_mode, **scenario)``: ``scenario`` holds the fields of
    :class:`UAVExplorationEnv` (``size``, ``uavs``, ``max_steps``, ...; ``seed`` optional)."""
    return UAVParallelEnv(render_mode=render_mode, **scenario)


class UAVParallelEnv(ParallelEnv):
    """PettingZoo view of one world; see the module docs for the spaces, infos and state."""

    metadata = {"name": "ergn_uav_v0", "render_modes": ["rgb_array"], "is_parallelizable": True,
                "render_fps": 5}

    def __init__(self, render_mode: str | None = None, **scenario):
        for key in ("batch_size", "device"):
            if key in scenario:
                raise ValueError(f"parallel_env: {key} is fixed (one world on the CPU)")
        self.env = UAVExplorationEnv(**scenario, batch_size=[1], render_mode=render_mode)
        self.render_mode = render_mode
        n = self.env.n_agents
        self.possible_agents = [f"uav_{i}" for i in range(n)]
        self.agents: list[str] = []
        self._obs_space = _observation_box(self.env)
        self._action_space = spaces.Discrete(NUM_ACTIONS)
        self.state_space = _state_box(self.env)
        self._td = None

    # ------------------------------------------------------------------ spaces
    def observation_space(self, agent: str) -> spaces.Box:
        """The same ``Box(obs_dim)`` object for every agent and call."""
        self._check_agent(agent)
        return self._obs_space

    def action_space(self, agent: str) -> spaces.Discrete:
        """The same ``Discrete(5)`` object for every agent and call."""
        self._check_agent(agent)
        return self._action_space

    def _check_agent(self, agent: str) -> None:
        if agent not in self.possible_agents:
            raise KeyError(f"unknown agent {agent!r}; agents are uav_0 .. uav_{self.num_uavs - 1}")

    @property
    def num_uavs(self) -> int:
        return self.env.n_agents

    @property
    def state_layout(self) -> list[tuple[str, int, int]]:
        """``[(name, start, stop), ...]`` of :meth:`state`: explored, position, energy, status."""
        cells, n = self.env.size ** 2, self.num_uavs
        sizes = [("explored", cells), ("position", 2 * n), ("energy", n), ("status", n)]
        out, start = [], 0
        for name, size in sizes:
            out.append((name, start, start + size))
            start += size
        return out

    # ------------------------------------------------------------------ episode
    def reset(self, seed: int | None = None, options: dict | None = None):
        """Start an episode. ``seed`` reseeds the world's generator first; ``options`` may give
        ``"position"`` (int ``[N, 2]``, ``(x, y)``) and/or ``"energy"`` (int ``[N]``) to start
        from (other keys are ignored). Returns ``(observations, infos)``."""
        if seed is not None:
            self.env.set_seed(int(seed))
        given = {k: torch.as_tensor(np.asarray(v)).unsqueeze(0)
                 for k, v in (options or {}).items() if k in ("position", "energy")}
        if given:
            td = TensorDict({GROUP: TensorDict(given, batch_size=[1, self.num_uavs])},
                            batch_size=[1])
            self._td = self.env.reset(td, set_state=True)
        else:
            self._td = self.env.reset()
        self.agents = list(self.possible_agents)
        return self._observations(self._td), self._infos(self._td)

    def step(self, actions: dict):
        """One step of every UAV. Returns ``(observations, rewards, terminations, truncations,
        infos)``, dicts keyed by agent; after the last step ``agents`` is ``[]``."""
        if not self.agents:
            raise RuntimeError("step() after the episode ended: call reset() first")
        missing = [a for a in self.agents if a not in actions]
        if missing:
            raise KeyError(f"step: no action for {missing} (every agent acts, faulty ones too)")
        act = torch.as_tensor([int(actions[a]) for a in self.possible_agents]).view(1, -1)
        td = self._td.clone(False)
        td.set(ACTION, act)
        nxt = self.env.step(td).get("next")
        self._td = nxt
        term, trunc = bool(nxt.get("terminated").item()), bool(nxt.get("truncated").item())
        reward = nxt.get(REWARD)[0, :, 0].tolist()
        agents = self.possible_agents
        out = (self._observations(nxt), dict(zip(agents, reward)), dict.fromkeys(agents, term),
               dict.fromkeys(agents, trunc), self._infos(nxt))
        if term or trunc:
            self.agents = []
        return out

    def state(self) -> np.ndarray:
        """The global state, float32 ``[L*L + 4N]`` (layout: :attr:`state_layout`)."""
        if self._td is None:
            raise RuntimeError("state() before reset()")
        td = self._td
        parts = [td.get("explored")[0].reshape(-1), td.get(POSITION)[0].reshape(-1),
                 td.get(ENERGY)[0], td.get(STATUS)[0]]
        return torch.cat([p.to(torch.float32) for p in parts]).numpy()

    def render(self):
        """An RGB frame ``uint8 [H, W, 3]`` with ``render_mode="rgb_array"`` (else None)."""
        if self.render_mode is None:
            logger.warn("render() without a render_mode: pass render_mode='rgb_array'")
            return None
        return self.env.render(world=0)

    def close(self) -> None:
        self.env.close()

    # ------------------------------------------------------------------ conversion
    def _observations(self, td) -> dict:
        obs = td.get(OBSERVATION)[0].numpy().copy()
        return {a: obs[i] for i, a in enumerate(self.possible_agents)}

    def _infos(self, td) -> dict:
        status = td.get(STATUS)[0].tolist()
        energy = td.get(ENERGY)[0].tolist()
        position = td.get(POSITION)[0].numpy().copy()
        adjacency = td.get(ADJACENCY)[0].numpy().copy()
        infos = {a: {"status": status[i], "energy": energy[i], "position": position[i],
                     "adjacency": adjacency[i]} for i, a in enumerate(self.possible_agents)}
        lost = td.get(LOST, None)
        if lost is not None:  # env.loss_prob on: lost UAVs stay agents, flagged here
            for a, flag in zip(self.possible_agents, lost[0].tolist()):
                infos[a]["lost"] = flag
        return infos


def _observation_box(env: UAVExplorationEnv) -> spaces.Box:
    """Per-feature bounds from the env's observation layout (unknown features: unbounded)."""
    low = np.full(env.obs_dim, -np.inf, dtype=np.float32)
    high = np.full(env.obs_dim, np.inf, dtype=np.float32)
    for name, start, stop in env.observation_layout:
        low[start:stop], high[start:stop] = _FEATURE_BOUNDS.get(name, (-np.inf, np.inf))
    return spaces.Box(low, high, dtype=np.float32)


def _state_box(env: UAVExplorationEnv) -> spaces.Box:
    """Bounds of :meth:`UAVParallelEnv.state`."""
    cells, n, size = env.size ** 2, env.n_agents, env.size
    high = np.concatenate([np.ones(cells), np.full(2 * n, size - 1), np.full(n, np.inf),
                           np.ones(n)]).astype(np.float32)
    return spaces.Box(np.zeros_like(high), high, dtype=np.float32)

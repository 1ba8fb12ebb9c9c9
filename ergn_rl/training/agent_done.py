"""Collector post-processing for parameter-shared multi-agent DQN.

TorchRL's ``DQNLoss`` needs done/terminated flags with the reward's shape ``[..., N, 1]``
under ``("next", "agents", ...)``; the environment emits them once per world (``[..., 1]``).

| reads                         | writes                                      |
|-------------------------------|---------------------------------------------|
| ``("next", "done")`` [*B, 1]    | ``("next", "agents", "done")`` [*B, N, 1]     |
| ``("next", "terminated")``      | ``("next", "agents", "terminated")``          |
| ``("next", "agents", "reward")`` | ``("next", "agents", "train_reward")`` (x scale) |
"""

from __future__ import annotations

from tensordict import TensorDictBase


class AgentDone:
    """Expand world-level done flags to every agent and scale the reward used for TD targets.

    Args:
        reward_scale: factor applied to ``("next", "agents", "reward")``; the result goes to
            ``("next", "agents", "train_reward")`` so logged returns keep the env's units.

    Example:
        >>> from tensordict import TensorDict
        >>> import torch
        >>> td = TensorDict({"next": {"done": torch.ones(4, 1, dtype=torch.bool),
        ...     "terminated": torch.zeros(4, 1, dtype=torch.bool),
        ...     "agents": TensorDict({"reward": torch.ones(4, 3, 1)}, [4, 3])}}, [4])
        >>> AgentDone(0.1)(td)["next", "agents", "done"].shape
        torch.Size([4, 3, 1])
    """

    flags = ("done", "terminated")

    def __init__(self, reward_scale: float = 1.0) -> None:
        self.reward_scale = float(reward_scale)

    def __call__(self, td: TensorDictBase) -> TensorDictBase:
        nxt = td.get("next")
        agents = nxt.get("agents")
        n_agents = agents.shape[-1]
        for flag in self.flags:
            value = nxt.get(flag)  # [*B, 1]
            agents.set(flag, value.unsqueeze(-2).expand(*value.shape[:-1], n_agents, 1))
        agents.set("train_reward", agents.get("reward") * self.reward_scale)
        return td

"""Per-agent done flags for TorchRL's ``DQNLoss``.

The loss needs done/terminated flags with the reward's shape ``[..., N, 1]`` under
``("next", "agents", ...)``; the environment emits them once per world (``[..., 1]``). TorchRL's
multi-agent examples do this with a collector ``postproc``; torchrl 0.14.1 ships none, so here
it is.

| reads                                         | writes                                         |
|-----------------------------------------------|------------------------------------------------|
| ``("next", "done" / "terminated")`` [*B, 1]   | ``("next", "agents", "done" / ...)`` [*B, N, 1] |
"""

from __future__ import annotations

from tensordict import TensorDictBase


class AgentDone:
    """Expand the world-level done flags to every agent.

    Example:
        >>> import torch
        >>> from tensordict import TensorDict
        >>> td = TensorDict({"next": {"done": torch.ones(4, 1, dtype=torch.bool),
        ...     "terminated": torch.zeros(4, 1, dtype=torch.bool),
        ...     "agents": TensorDict({"reward": torch.ones(4, 3, 1)}, [4, 3])}}, [4])
        >>> AgentDone()(td)["next", "agents", "done"].shape
        torch.Size([4, 3, 1])
    """

    flags = ("done", "terminated")

    def __call__(self, td: TensorDictBase) -> TensorDictBase:
        nxt = td.get("next")
        agents = nxt.get("agents")
        n_agents = agents.shape[-1]
        for flag in self.flags:
            value = nxt.get(flag)  # [*B, 1]
            agents.set(flag, value.unsqueeze(-2).expand(*value.shape[:-1], n_agents, 1))
        return td


class Postproc:
    """Run collector post-processing steps in order (``AgentDone``, then ``TrainingReward``)."""

    def __init__(self, *steps) -> None:
        self.steps = steps

    def __call__(self, td: TensorDictBase) -> TensorDictBase:
        for step in self.steps:
            td = step(td)
        return td

"""The TD target's reward: the environment's per-UAV reward, shaped for learning.

The environment's reward (``("next", "agents", "reward")``) is never changed and is what the
logged returns sum; :class:`TrainingReward` writes a separate ``("next", "agents",
"train_reward")`` that ``DQNLoss`` reads::

    train_reward_i = scale * ((1 - team) * r_i + team * mean_j r_j
                              + rescuer_bonus * rescues_i + stranded_bonus * revives_i)

| term             | formula                                                  | default | paper |
|------------------|----------------------------------------------------------|---------|-------|
| ``scale``          | a constant factor on everything                          | 0.1     | 0.1   |
| ``team``           | share of the swarm-mean reward in each UAV's target      | 0.5     | 0     |
| ``rescuer_bonus``  | per UAV repaired this step within rescue range of ``i``  | 30      | 0     |
| ``stranded_bonus`` | per such UAV that was already faulty when the step began | 30      | 0     |

(defaults of ``recipe=base``, and so of ``guide_margin``, and of ``recipe=paper``; the ``no_*``
recipes zero one term each.)
``team`` lets a rescuer share the rescued UAV's later discoveries. ``rescues_i`` counts the UAVs
repaired this step within rescue range of UAV ``i``, a rescuer (healthy after the step, with
energy to spare before it); ``revives_i`` counts the ones among them that were faulty when the
step began: a stranded UAV reached, not a partner caught in the step it ran dry, which a hovering
pair earns without exploring. A repaired UAV is one healthy after the step whose energy before it
was ``<= energy_cost``. With ``team = rescuer_bonus = stranded_bonus = 0`` the target is the
paper's per-UAV reward times ``scale``.

| reads                                                        | writes                      |
|--------------------------------------------------------------|-----------------------------|
| ``("next", "agents", "reward")`` [*B, N, 1]                    | ``("next", "agents",          |
| ``("next", "agents", "position" / "status")`` (rescue credit)  | "train_reward")`` [*B, N, 1]  |
| ``("agents", "energy" / "status")`` before the step (credit)   |                             |
"""

from __future__ import annotations

import torch
from tensordict import TensorDictBase

from ergn_rl.envs.keys import ENERGY, POSITION, REWARD, STATUS, TRAIN_REWARD


class TrainingReward:
    """Collector postproc writing the shaped TD-target reward (see the module's table).

    Args:
        scale: overall factor.
        team: weight in ``[0, 1]`` of the swarm-mean reward.
        rescuer_bonus: reward (environment units) to a rescuer per UAV it repaired this step.
        stranded_bonus: extra reward per repaired UAV that was faulty when the step began.
        rescue_d2: the rescue range as a squared integer distance (the env's ``rescue_d2``).
        energy_cost: the scenario's energy spent per step (tells who ran dry).

    Example:
        >>> from tensordict import TensorDict
        >>> td = TensorDict({"next": {"agents": TensorDict(
        ...     {"reward": torch.tensor([[[4.0], [0.0]]])}, [1, 2])}}, [1])
        >>> TrainingReward(scale=0.1, team=0.5)(td)["next", "agents", "train_reward"].flatten()
        tensor([0.3000, 0.1000])
    """

    def __init__(self, scale: float = 1.0, team: float = 0.0, rescuer_bonus: float = 0.0,
                 stranded_bonus: float = 0.0, rescue_d2: int = 1, energy_cost: int = 1) -> None:
        self.scale, self.team = float(scale), float(team)
        self.rescuer_bonus, self.stranded_bonus = float(rescuer_bonus), float(stranded_bonus)
        self.rescue_d2, self.energy_cost = int(rescue_d2), int(energy_cost)

    def __call__(self, td: TensorDictBase) -> TensorDictBase:
        agents = td.get("next").get("agents")
        reward = agents.get(REWARD[1])
        if self.team:
            reward = (1 - self.team) * reward + self.team * reward.mean(-2, keepdim=True)
        if self.rescuer_bonus or self.stranded_bonus:
            rescues, revives = (x.unsqueeze(-1).to(reward.dtype) for x in self.rescue_credit(td))
            reward = reward + self.rescuer_bonus * rescues + self.stranded_bonus * revives
        agents.set(TRAIN_REWARD[1], reward * self.scale)
        return td

    def rescue_credit(self, td: TensorDictBase) -> tuple[torch.Tensor, torch.Tensor]:
        """``(rescues, revives)`` long ``[*B, N]``: the UAVs each one repaired this step, and
        how many of those were faulty when the step began."""
        nxt = td.get("next")
        low = td.get(ENERGY) <= self.energy_cost  # dry after spending, or faulty
        was_healthy, healthy = td.get(STATUS), nxt.get(STATUS)
        repaired, rescuer = healthy & low, healthy & ~low
        pos = nxt.get(POSITION)
        d2 = (pos.unsqueeze(-2) - pos.unsqueeze(-3)).pow(2).sum(-1)
        eye = torch.eye(pos.shape[-2], dtype=torch.bool, device=pos.device)
        near = (d2 <= self.rescue_d2) & ~eye  # [*B, N, N]: i, j within rescue range
        rescues = (near & repaired.unsqueeze(-2)).sum(-1) * rescuer
        revives = (near & (repaired & ~was_healthy).unsqueeze(-2)).sum(-1) * rescuer
        return rescues, revives


__all__ = ["TrainingReward"]

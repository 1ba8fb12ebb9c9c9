"""Collector post-processing for parameter-shared multi-agent DQN.

TorchRL's ``DQNLoss`` needs done/terminated flags with the reward's shape ``[..., N, 1]``
under ``("next", "agents", ...)``; the environment emits them once per world (``[..., 1]``).
The TD target also reads a *training reward*, derived here from the environment's reward
(which is logged unchanged):

    r'_i = r_i - (1 - global_weight) * (explored - L*L) / global_scale
    train_reward_i = scale * ((1 - team) * r'_i + team * mean_j r'_j + rescue_bonus * new_repairs
                              + partner_bonus * paired_i + rescuer_bonus * rescues_i
                              + stranded_bonus * revives_i - strand_penalty * stranded_i)

``team`` mixes each UAV's reward with the swarm's mean (so a rescuer shares the rescued UAV's
later discoveries) and ``rescue_bonus`` pays every UAV of a world for each repair event in it.
``paired_i`` is 1 when UAV i is healthy after the step and another healthy UAV is within
``rescue_range`` of it (squared distance ``<= rescue_d2``), i.e. a partner that would rescue it
at once if it ran dry: ``partner_bonus`` is a dense signal for the side-by-side pairs that keep a
swarm alive, where ``rescue_bonus`` only pays at the (rare, delayed) repair itself.
The last three terms give a repair's credit to the UAVs whose actions made it: ``rescues_i`` counts
the UAVs repaired this step within rescue range of UAV i (a rescuer: healthy after spending),
``revives_i`` the ones among them that were already faulty when the step began (a stranded UAV
reached, not a partner caught in the step it ran dry: hovering pairs earn that one for free), and
``stranded_i`` is 1 when UAV i ran dry this step and nobody repaired it (a fault far from help,
usually for good: the learned swarms lose most UAVs that way in the first wave, steps 20-40).
A repaired UAV is one healthy after the step whose energy before it was ``<= energy_cost``.
``global_weight`` scales the paper's global term (eq. 2), the same for every UAV and every
action: below 1 it shrinks the part of the Q-values that no action changes. With ``team=0,
rescue_bonus=0, global_weight=1`` the target is the paper's per-UAV reward (times ``scale``).

| reads                                  | writes                                        |
|----------------------------------------|-----------------------------------------------|
| ``("next", "done" / "terminated")``      | ``("next", "agents", "done" / "terminated")``   |
| [*B, 1]                                | [*B, N, 1]                                    |
| ``("next", "agents", "reward")``         | ``("next", "agents", "train_reward")``          |
| ``"repaired"``, ``("next", "repaired")`` |                                               |
| ``("next", "agents", "position" / "status")`` (partner, rescuer, strand) |           |
| ``("agents", "energy" / "status")`` (before the step: rescuer, revive, strand) |       |
| ``("next", "coverage")`` (global_weight)|                                               |
"""

from __future__ import annotations

import torch
from tensordict import TensorDictBase


class AgentDone:
    """Expand world-level done flags to every agent and build the TD-target reward.

    Args:
        reward_scale: overall factor of the training reward.
        team: weight in ``[0, 1]`` of the swarm-mean reward in each UAV's training reward.
        rescue_bonus: reward (environment units) given to every UAV per repair event.
        global_weight: weight of the global term ``(explored - cells) / global_scale``.
        partner_bonus: reward (environment units) per step to each healthy UAV with a healthy
            partner within rescue range.
        rescuer_bonus: reward (environment units) to a rescuer per UAV it repaired this step.
        stranded_bonus: extra reward (environment units) to a rescuer per UAV it repaired that
            was already faulty when the step began.
        strand_penalty: penalty (environment units) to a UAV that ran dry unrepaired.
        rescue_d2: the rescue range as a squared integer distance (``floor(rescue_range**2)``).
        energy_cost: the scenario's energy spent per step (tells who ran dry).
        cells, global_scale: the scenario's ``L*L`` and ``global_scale`` (read when
            ``global_weight != 1``).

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

    def __init__(self, reward_scale: float = 1.0, team: float = 0.0,
                 rescue_bonus: float = 0.0, global_weight: float = 1.0, cells: int = 900,
                 global_scale: float = 100.0, partner_bonus: float = 0.0,
                 rescuer_bonus: float = 0.0, strand_penalty: float = 0.0,
                 rescue_d2: int = 1, energy_cost: int = 1, stranded_bonus: float = 0.0) -> None:
        self.reward_scale = float(reward_scale)
        self.global_weight = float(global_weight)
        self.cells = int(cells)
        self.global_scale = float(global_scale)
        self.team = float(team)
        self.rescue_bonus = float(rescue_bonus)
        self.partner_bonus = float(partner_bonus)
        self.rescuer_bonus = float(rescuer_bonus)
        self.strand_penalty = float(strand_penalty)
        self.stranded_bonus = float(stranded_bonus)
        self.rescue_d2 = int(rescue_d2)
        self.energy_cost = int(energy_cost)

    def __call__(self, td: TensorDictBase) -> TensorDictBase:
        nxt = td.get("next")
        agents = nxt.get("agents")
        n_agents = agents.shape[-1]
        for flag in self.flags:
            value = nxt.get(flag)  # [*B, 1]
            agents.set(flag, value.unsqueeze(-2).expand(*value.shape[:-1], n_agents, 1))
        reward = agents.get("reward")
        if self.global_weight != 1.0:
            glob = (nxt.get("coverage") - self.cells).to(reward.dtype) / self.global_scale
            reward = reward - (1.0 - self.global_weight) * glob.unsqueeze(-2)
        if self.team:
            reward = (1 - self.team) * reward + self.team * reward.mean(-2, keepdim=True)
        if self.rescue_bonus:
            new_repairs = (nxt.get("repaired") - td.get("repaired")).clamp_min(0)  # [*B, 1]
            reward = reward + self.rescue_bonus * new_repairs.unsqueeze(-2).to(reward.dtype)
        if self.partner_bonus:
            reward = reward + self.partner_bonus * self.paired(nxt).unsqueeze(-1).to(reward.dtype)
        if self.rescuer_bonus or self.stranded_bonus or self.strand_penalty:
            rescues, revives, stranded = (x.unsqueeze(-1).to(reward.dtype)
                                          for x in self.rescue_credit(td))
            reward = (reward + self.rescuer_bonus * rescues + self.stranded_bonus * revives
                      - self.strand_penalty * stranded)
        agents.set("train_reward", reward * self.reward_scale)
        return td

    def in_range(self, state: TensorDictBase) -> torch.Tensor:
        """bool ``[*B, N, N]``: UAVs i != j within rescue range of each other."""
        pos = state.get(("agents", "position"))
        d2 = (pos.unsqueeze(-2) - pos.unsqueeze(-3)).pow(2).sum(-1)
        n = pos.shape[-2]
        return (d2 <= self.rescue_d2) & ~torch.eye(n, dtype=torch.bool, device=pos.device)

    def paired(self, state: TensorDictBase) -> torch.Tensor:
        """bool ``[*B, N]``: healthy with another healthy UAV within rescue range."""
        healthy = state.get(("agents", "status"))
        return healthy & (self.in_range(state) & healthy.unsqueeze(-2)).any(-1)

    def rescue_credit(self, td: TensorDictBase) -> tuple:
        """``(rescues, revives, stranded)`` ``[*B, N]``: UAVs each one repaired this step (long),
        how many of those were faulty when the step began (long), and whether it ran dry
        unrepaired (bool)."""
        nxt = td.get("next")
        low = td.get(("agents", "energy")) <= self.energy_cost  # dry after spending, or faulty
        was_healthy = td.get(("agents", "status"))
        healthy = nxt.get(("agents", "status"))
        repaired = healthy & low
        rescuer = healthy & ~low
        near = self.in_range(nxt)
        rescues = (near & repaired.unsqueeze(-2)).sum(-1) * rescuer
        revives = (near & (repaired & ~was_healthy).unsqueeze(-2)).sum(-1) * rescuer
        return rescues, revives, low & was_healthy & ~healthy

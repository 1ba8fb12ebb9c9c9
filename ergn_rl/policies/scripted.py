"""Scripted baselines that bracket the learned policies: ``random`` from below, ``frontier``
from above. Both are TensorDictModules over the environment's keys, so
``python -m ergn_rl.evaluate algo=frontier`` runs them through the same evaluation as a
checkpoint, and users can compare their own agents against them.

| reads                                          | writes                         |
|------------------------------------------------|--------------------------------|
| ``("agents", "position")`` int [*B, N, 2]        | ``("agents", "action")`` [*B, N] |
| ``("agents", "status")`` bool [*B, N]            |                                |
| ``"explored"`` bool [*B, L, L]                   |                                |
"""

from __future__ import annotations

import torch
from tensordict import TensorDictBase
from tensordict.nn import TensorDictModuleBase

POSITION, STATUS, ACTION = ("agents", "position"), ("agents", "status"), ("agents", "action")
FORWARD, BACKWARD, LEFT, RIGHT, HOVER = range(5)  # SCENARIO.md's action order


def move_towards(position: torch.Tensor, target: torch.Tensor) -> torch.Tensor:
    """The action that shortens the larger of |dx|, |dy| (hover when on target).

    ``position``/``target``: int ``[..., 2]`` as (x, y) -> long actions ``[...]``.
    """
    dx, dy = (target - position).unbind(-1)
    along_x = (dx.abs() >= dy.abs()) & (dx != 0)
    action = torch.full_like(dx, HOVER)
    action = torch.where(dy > 0, FORWARD, torch.where(dy < 0, BACKWARD, action))
    return torch.where(along_x, torch.where(dx > 0, RIGHT, LEFT), action).long()


class RandomPolicy(TensorDictModuleBase):
    """Uniformly random actions (seeded), shaped like ``("agents", "status")``."""

    in_keys = [STATUS]
    out_keys = [ACTION]

    def __init__(self, seed: int = 0, n_actions: int = 5) -> None:
        super().__init__()
        self.n_actions = n_actions
        self.generator = torch.Generator().manual_seed(seed)

    def forward(self, td: TensorDictBase) -> TensorDictBase:
        status = td.get(STATUS)
        action = torch.randint(self.n_actions, status.shape, generator=self.generator)
        td.set(ACTION, action.to(status.device))
        return td


class FrontierExplorer(TensorDictModuleBase):
    """A greedy frontier explorer that also rescues, with a view of the whole map.

    Each healthy UAV heads for the nearest unexplored cell (Manhattan distance) among the cells
    for which it is the closest healthy UAV (a Voronoi split, so the swarm spreads out); when no
    such cell is left it takes the nearest unexplored cell anywhere. Each faulty UAV is claimed
    by its nearest healthy UAV, which abandons exploring and flies to it (within one unit the
    environment repairs it). Vectorised over worlds, UAVs and cells: cost O(B * N * L^2).
    """

    in_keys = [POSITION, STATUS, "explored"]
    out_keys = [ACTION]

    def forward(self, td: TensorDictBase) -> TensorDictBase:
        pos, healthy, explored = td.get(POSITION), td.get(STATUS), td.get("explored")
        batch = healthy.shape[:-1]
        pos, healthy = pos.reshape(-1, *pos.shape[-2:]), healthy.reshape(-1, healthy.shape[-1])
        explored = explored.reshape(-1, *explored.shape[-2:])
        worlds, n = healthy.shape
        size = explored.shape[-1]
        xs, ys = torch.meshgrid(torch.arange(size, device=pos.device),
                                torch.arange(size, device=pos.device), indexing="ij")
        cells = torch.stack([xs.reshape(-1), ys.reshape(-1)], -1)  # [C, 2], C = L*L, (x, y)

        # exploration target: nearest unexplored cell, preferring the ones this UAV is closest to
        dist = (pos[:, :, None, :] - cells[None, None]).abs().sum(-1)  # [W, N, C]
        big = 4 * size
        nearest_healthy = torch.where(healthy[..., None], dist, big).min(1, keepdim=True).values
        cost = dist + big * (dist > nearest_healthy)
        unexplored = ~explored.reshape(worlds, 1, -1)
        cost = torch.where(unexplored, cost, 3 * big)
        target = cells[cost.argmin(-1)]  # [W, N, 2]
        target = torch.where(unexplored.any(-1, keepdim=True), target, pos)

        # rescue target: every faulty UAV is claimed by its nearest healthy UAV
        gap = (pos[:, :, None, :] - pos[:, None, :, :]).abs().sum(-1)  # [W, N(h), N(f)]
        pair = healthy[:, :, None] & ~healthy[:, None, :]
        gap = torch.where(pair, gap, big)
        claimer = gap.argmin(1)  # [W, N(f)]: nearest healthy UAV of each faulty one
        claims = pair & (claimer[:, None, :] == torch.arange(n, device=pos.device)[None, :, None])
        claimed_gap = torch.where(claims, gap, big)
        has_claim = claims.any(-1)  # [W, N(h)]
        victim = claimed_gap.argmin(-1)  # closest faulty UAV this one claimed
        rescue_target = torch.gather(pos, 1, victim[..., None].expand(-1, -1, 2))
        target = torch.where(has_claim[..., None], rescue_target, target)

        action = move_towards(pos, target)
        td.set(ACTION, torch.where(healthy, action, HOVER).reshape(*batch, n))
        return td


SCRIPTED = {"random": RandomPolicy, "frontier": FrontierExplorer}


def make_scripted_policy(name: str, env=None, seed: int = 0) -> TensorDictModuleBase:
    """``"random"`` or ``"frontier"`` -> a TensorDictModule writing ``("agents", "action")``."""
    if name not in SCRIPTED:
        raise ValueError(f"invalid config: algo={name!r}; scripted policies: {', '.join(SCRIPTED)}")
    return RandomPolicy(seed) if name == "random" else FrontierExplorer()

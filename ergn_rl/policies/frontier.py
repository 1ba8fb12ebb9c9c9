"""The greedy frontier explorer with a view of the whole map (the ``frontier`` baseline).

| reads                                      | writes                           |
|--------------------------------------------|----------------------------------|
| ``("agents", "position")`` int [*B, N, 2]    | ``("agents", "action")`` [*B, N] |
| ``("agents", "status")`` bool [*B, N]        |                                  |
| ``"explored"`` bool [*B, L, L]               |                                  |
| ``("agents", "guide_mask")`` bool [*B, N]    | (optional: UAVs to decide for)   |
| ``("agents", "lost")`` bool [*B, N]          | (optional: ``loss_prob`` on)     |

The decision rule (same as :class:`ReferenceFrontierExplorer`, decision for decision): each
healthy UAV heads for the unexplored cell of least cost ``d + 4L * (d > d_min)``, where ``d`` is
its Manhattan distance to the cell and ``d_min`` the nearest healthy UAV's (a Voronoi split: the
cells it is a closest UAV of come first), ties to the lowest flat index ``x * L + y``. Each faulty
UAV is claimed by its nearest healthy UAV (lowest index on ties), which flies to the closest one
it claimed instead. Faulty UAVs hover. A lost UAV (``("agents", "lost")``, with the env's
``loss_prob`` on: this explorer sees the whole state) is never claimed.
"""

from __future__ import annotations

import torch
from tensordict import TensorDictBase
from tensordict.nn import TensorDictModuleBase

from ergn_rl.policies.grid import (
    ACTION,
    GUIDE_MASK,
    HOVER,
    LOST,
    POSITION,
    STATUS,
    claim,
    flat_entries,
    flat_optional,
    frontier_cells,
    move_towards,
)


def rescue_targets(pos: torch.Tensor, healthy: torch.Tensor, lost: torch.Tensor | None = None):
    """Every faulty UAV (lost ones excepted) is claimed by its nearest healthy one (Manhattan,
    lowest index on ties); a claimer targets the closest faulty UAV it claimed (lowest index on
    ties). O(W N F), F the most faulty UAVs in a world.

    ``pos`` int [W, N, 2], ``healthy`` bool [W, N], ``lost`` bool [W, N] or None
    -> ``(target [W, N, 2], has_claim [W, N])``.
    """
    rescuable = ~healthy if lost is None else ~healthy & ~lost
    faulty_count = rescuable.sum(1)
    most = int(faulty_count.max()) if healthy.numel() else 0
    if most == 0 or not bool(healthy.any()):
        return pos, torch.zeros_like(healthy)
    faulty = torch.argsort((~rescuable).to(torch.int8), dim=1, stable=True)[:, :most]  # [W, F]
    valid = torch.arange(most, device=pos.device) < faulty_count[:, None]
    spot = torch.gather(pos, 1, faulty[..., None].expand(-1, -1, 2))  # ascending UAV order
    gap = (pos[:, :, None, :] - spot[:, None, :, :]).abs().sum(-1)  # [W, N, F]
    victim, has_claim = claim(gap, healthy[:, :, None] & valid[:, None, :])
    return torch.gather(spot, 1, victim[..., None].expand(-1, -1, 2)), has_claim


def frontier_actions(pos, healthy, explored, need=None, lost=None) -> torch.Tensor:
    """Actions long ``[W, N]`` of the frontier rule (module docstring); only the UAVs in
    ``need`` (bool ``[W, N]``, ``None``: all) are decided, the others get HOVER; ``lost``
    (bool ``[W, N]`` or None) are never claimed."""
    rescue, has_claim = rescue_targets(pos, healthy, lost)
    active = healthy if need is None else healthy & need
    target = torch.where(has_claim[..., None], rescue, pos)
    rows = (active & ~has_claim).nonzero()
    if rows.numel():
        worlds, group = torch.unique(rows[:, 0], return_inverse=True)
        sub = (pos, healthy, explored)
        if worlds.numel() < healthy.shape[0]:  # only the worlds with a UAV to decide for
            sub = tuple(x[worlds] for x in sub)
        target[rows[:, 0], rows[:, 1]] = frontier_cells(
            ~sub[2], sub[0], sub[1], group, target[rows[:, 0], rows[:, 1]])
    return torch.where(active, move_towards(pos, target), HOVER)


class FrontierExplorer(TensorDictModuleBase):
    """A greedy frontier explorer that also rescues, with a view of the whole map (module doc).

    Work ``O(B L^2)`` per step (+ ``O(B N F)`` for the rescue claims, F faulty UAVs): three
    Manhattan distance transforms per world (:func:`~ergn_rl.policies.grid.frontier_cells`),
    read at the UAVs' cells. Takes exactly the decisions of :class:`ReferenceFrontierExplorer`
    (``O(B N L^2)``). With ``("agents", "guide_mask")`` (bool ``[*B, N]``) in the input only
    the masked UAVs are decided (the others get HOVER), and only their worlds are transformed.
    """

    in_keys = [POSITION, STATUS, "explored"]
    out_keys = [ACTION]
    mask_key = GUIDE_MASK

    def forward(self, td: TensorDictBase) -> TensorDictBase:
        batch, (pos, healthy, explored) = flat_entries(td, POSITION, STATUS, "explored")
        need = td.get(self.mask_key, None)
        need = None if need is None else need.reshape(healthy.shape)
        action = frontier_actions(pos, healthy, explored, need, flat_optional(td, LOST, batch))
        td.set(ACTION, action.reshape(*batch, healthy.shape[-1]))
        return td


class ReferenceFrontierExplorer(TensorDictModuleBase):
    """The original ``O(B N L^2)`` frontier explorer, kept as the reference for
    :class:`FrontierExplorer` (tests and ``benchmarks/guide.py``): it builds ``[W, N, L^2]``
    distance tensors every step."""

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

        # rescue target: every faulty UAV (not lost) is claimed by its nearest healthy UAV
        gap = (pos[:, :, None, :] - pos[:, None, :, :]).abs().sum(-1)  # [W, N(h), N(f)]
        pair = healthy[:, :, None] & ~healthy[:, None, :]
        lost = td.get(LOST, None)
        if lost is not None:
            pair = pair & ~lost.reshape(worlds, 1, n)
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

"""A decentralised frontier explorer: each UAV decides from what it could know (``local_frontier``).

| reads                                      | writes                                      |
|--------------------------------------------|---------------------------------------------|
| ``("agents", "position")`` int [*B, N, 2]    | ``("agents", "action")`` long [*B, N]         |
| ``("agents", "status")`` bool [*B, N]        | ``("agents", "lf_map")`` int64 [*B, N, L, M]  |
| ``("agents", "adjacency")`` bool [*B, N, N]  | ``("agents", "lf_seen")`` int64 [*B, N, N]    |
| ``"is_init"`` bool [*B, 1] (optional)        | ``"lf_clock"`` int64 [*B, 1]                  |
| ``("agents", "link_up")`` [*B, N, N] (opt.)  |                                             |
| the three state keys (from the last step)  |                                             |

Knowledge (:mod:`ergn_rl.policies.knowledge`): the cells a UAV explored itself plus the maps of
its connected component, merged every step; its latest record (cell, status) of every UAV it
heard of, directly or through others. The memory travels in the tensordict (the ``lf_*`` keys,
kept by ``step_mdp``): it starts afresh where ``"is_init"`` is set (``InitTracker``, which
evaluation uses) or when the keys are absent (a tensordict straight from ``env.reset()``).
Call the module once per environment step.

Decisions: the ``frontier`` rule (:mod:`ergn_rl.policies.frontier`) applied within each
connected component, with the component's shared map and records instead of the true ones (all
members know the same, so they agree). For each healthy UAV ``i`` (faulty UAVs hover):

- **Rescue.** Each faulty UAV that ``i``'s component has a record of is claimed by the
  component's healthy member nearest to the recorded cell (Manhattan, lowest index on ties);
  ``i`` flies to the nearest one it claimed (lowest index on ties). Faulty UAVs do not move, so
  the recorded cell is exact; a record turns healthy when a newer record says so (shared by the
  rescuers when they meet), or when the recorded cell is within comm range and the UAV is not
  heard there (it was rescued and left). Other components may send a rescuer of their own.
- **Explore.** Otherwise the cell unexplored on its map of least cost ``d + 4L * (d > d_min)``,
  ``d_min`` over the component's healthy members (a Voronoi split among the UAVs whose current
  positions it knows; the last known positions of the others are stale, and they are out of
  range), ties to the lowest flat index; it hovers when its map is full.

With every UAV in one component (a comm range spanning the map) the maps and records are exact
and the decisions are the ``frontier`` baseline's, decision for decision (tested).

Under the env's fault processes: knowledge is merged over the adjacency, which holds only the
links that are up and no lost UAV; a lost UAV is never heard again, so its record is never a
fault to rescue (a UAV lost at its fault event is out of the graph from that step on), and a
faulty record within comm range that is not heard counts as gone only over a link that is up
(``("agents", "link_up")``: a UAV knows which of its links work), not over a broken one.
"""

from __future__ import annotations

import torch
from tensordict import TensorDictBase
from tensordict.nn import TensorDictModuleBase

from ergn_rl.policies.grid import (
    ACTION,
    ADJACENCY,
    HOVER,
    LINK_UP,
    POSITION,
    STATUS,
    cell_xy,
    claim,
    flat_entries,
    flat_optional,
    frontier_cells,
    move_towards,
)
from ergn_rl.policies.knowledge import (
    bit_at,
    component_or,
    components,
    mark_own,
    neighbours,
    observe,
    row_masks,
    unpack_rows,
    words,
)

MAP, SEEN, CLOCK, IS_INIT = ("agents", "lf_map"), ("agents", "lf_seen"), "lf_clock", "is_init"


def rescue_claims(pos, healthy, seen, labels, size: int):
    """Claims on the faulty UAVs recorded in ``seen`` ``[W, N, N]``, decided within each
    component (``labels`` ``[W, N]``) as the frontier rule does within a world
    -> ``(target [W, N, 2], has_claim [W, N])``."""
    w, n = healthy.shape
    faulty = ((seen & 1) == 0) & healthy[:, :, None]  # [W, N(i), N(f)]; unknown (-1) is odd
    flag = faulty.any(1)
    count = flag.sum(1)
    most = int(count.max())
    if most == 0:
        return pos, torch.zeros_like(healthy)
    known = torch.argsort((~flag).to(torch.int8), dim=1, stable=True)[:, None, :most]
    known = known.expand(w, n, most)
    valid = torch.arange(most, device=pos.device) < count[:, None]
    valid = torch.gather(faulty, 2, known) & valid[:, None]
    spot = cell_xy((torch.gather(seen, 2, known) >> 1) % (size * size), size)  # [W, N, F, 2]
    victim, has_claim = claim((pos[:, :, None] - spot).abs().sum(-1), valid, labels)
    target = torch.gather(spot, 2, victim[:, :, None, None].expand(-1, -1, 1, 2)).squeeze(2)
    return target, has_claim


def window_radius(comm_d2: int, cap: int = 3) -> int:
    """The largest ``r <= cap`` with ``(2r - 1)^2 <= comm_d2``: a UAV nearer than ``i`` to a
    cell within Manhattan ``r`` of ``i`` is then within comm range of ``i`` (2 at range 4)."""
    radius = 0
    while radius < cap and (2 * radius + 1) ** 2 <= comm_d2:
        radius += 1
    return radius


def window_keys(maps, where, uav, rival, hear, radius: int) -> torch.Tensor:
    """Best key ``cost * L^2 + cell`` per query over its Chebyshev window of ``radius``, with
    ``d_min`` over the healthy UAVs it hears (``rival`` ``[R, D, 2]``, ``hear`` ``[R, D]``).
    A key of cost ``<= radius`` is the query's exact answer: every cell within Manhattan
    ``radius`` is in the window, and any member nearer to such a cell is one it hears."""
    size = maps.shape[-2]
    cells, big = size * size, 4 * size
    span = torch.arange(-radius, radius + 1, device=where.device)
    off = torch.stack(torch.meshgrid(span, span, indexing="ij"), -1).view(-1, 2)  # [K, 2]
    xy = where[:, None, :] + off
    valid = ((xy >= 0) & (xy < size)).all(-1)
    xy = xy.clamp(0, size - 1)
    cell = xy[..., 0] * size + xy[..., 1]
    dist = off.abs().sum(-1).expand_as(cell)
    near = dist
    for slot in range(rival.shape[1]):  # over neighbour slots, not over UAVs
        gap = (xy - rival[:, slot, None, :]).abs().sum(-1)
        near = torch.where(hear[:, slot, None], torch.minimum(near, gap), near)
    free = valid & ~bit_at(maps, uav[:, None], cell)
    cost = dist + big * (dist > near)
    return torch.where(free, cost * cells + cell, 3 * big * cells).amin(1)


def explore_targets(maps, pos, healthy, labels, rows) -> torch.Tensor:
    """Frontier targets ``[R, 2]`` of the UAVs ``rows`` (long ``[R, 2]`` of (world, uav)): the
    frontier rule on each component's map with its healthy members, O(L^2) per component."""
    w, i = rows.unbind(-1)
    n = pos.shape[1]
    groups, group = torch.unique(w * n + labels[w, i], return_inverse=True)
    gw, gl = groups // n, groups % n  # a component's label is a member: its map is the one
    members = healthy[gw] & (labels[gw] == gl[:, None])
    free = ~unpack_rows(maps[gw, gl], maps.shape[-2])
    return frontier_cells(free, pos[gw], members, group, pos[w, i])


def settle(maps, pos, healthy, labels, neighbour, rows, radius: int) -> torch.Tensor:
    """Targets ``[R, 2]`` of ``rows``: from the window where it settles them, else from
    :func:`explore_targets` (same answer, at O(L^2) per component)."""
    w, i = rows.unbind(-1)
    where = pos[w, i]
    if radius == 0:
        return explore_targets(maps, pos, healthy, labels, rows)
    index, ok = neighbour[0][w, i], neighbour[1][w, i]
    hear = ok & healthy[w[:, None], index]
    key = window_keys(maps, where, w * pos.shape[1] + i, pos[w[:, None], index], hear, radius)
    cells = maps.shape[-2] ** 2
    settled = key // cells <= radius
    target = torch.where(settled[:, None], cell_xy(key % cells, maps.shape[-2]), where)
    rest = (~settled).nonzero().squeeze(1)
    if rest.numel():
        target[rest] = explore_targets(maps, pos, healthy, labels, rows[rest])
    return target


def local_actions(maps, seen, pos, healthy, labels, neighbour, radius: int) -> torch.Tensor:
    """Actions long ``[W, N]`` from the knowledge state (module docstring)."""
    rescue, has_claim = rescue_claims(pos, healthy, seen, labels, maps.shape[-2])
    target = torch.where(has_claim[..., None], rescue, pos)
    rows = (healthy & ~has_claim).nonzero()
    if rows.numel():
        target[rows[:, 0], rows[:, 1]] = settle(maps, pos, healthy, labels, neighbour, rows,
                                                radius)
    return torch.where(healthy, move_towards(pos, target), HOVER)


class LocalFrontierExplorer(TensorDictModuleBase):
    """The decentralised frontier explorer (module docstring).

    Args:
        size: the map size L.
        comm_d2: the squared comm range (``env.config.comm_d2``), to tell that a recorded
            faulty UAV is gone from its cell.
        explore_radius: the environment's explore radius (what a UAV explores around itself).
    """

    in_keys = [POSITION, STATUS, ADJACENCY]
    out_keys = [ACTION, MAP, SEEN, CLOCK]

    def __init__(self, size: int = 30, comm_d2: int = 16, explore_radius: int = 0) -> None:
        super().__init__()
        self.size, self.comm_d2, self.explore_radius = int(size), int(comm_d2), int(explore_radius)
        # a buffer, so that .to(device) moves it (from_env builds it on the env's device)
        self.register_buffer("masks", row_masks(self.size, self.explore_radius),
                             persistent=False)
        self.radius = window_radius(self.comm_d2)  # of the exact window search before the maps

    @classmethod
    def from_env(cls, env=None) -> LocalFrontierExplorer:
        """Built for ``env``'s map size, comm range and explore radius, on its device
        (defaults, on the CPU, without one)."""
        if env is None:
            return cls()
        base = getattr(env, "base_env", env)
        cfg = base.config
        return cls(cfg.size, cfg.comm_d2, cfg.explore_radius).to(base.device)

    def _state(self, td: TensorDictBase, worlds: int, n: int, device):
        """``(maps, seen, clock)`` carried from the last step, fresh where a reset happened."""
        shape = (worlds, n, self.size, words(self.size))
        maps, seen, clock = td.get(MAP, None), td.get(SEEN, None), td.get(CLOCK, None)
        if maps is None or maps.numel() != worlds * n * shape[2] * shape[3]:
            fresh = torch.ones(worlds, dtype=torch.bool, device=device)
            maps = torch.zeros(shape, dtype=torch.long, device=device)
            seen = torch.full((worlds, n, n), -1, dtype=torch.long, device=device)
            clock = torch.zeros(worlds, dtype=torch.long, device=device)
        else:
            maps, seen = maps.reshape(shape).clone(), seen.reshape(worlds, n, n)
            clock = clock.reshape(worlds) + 1
            init = td.get(IS_INIT, None)
            fresh = torch.zeros_like(clock, dtype=torch.bool) if init is None else \
                init.reshape(worlds).to(device)
        if bool(fresh.any()):
            maps = torch.where(fresh[:, None, None, None], 0, maps)
            seen = torch.where(fresh[:, None, None], -1, seen)
            clock = torch.where(fresh, 0, clock)
        return maps, seen, clock

    def forward(self, td: TensorDictBase) -> TensorDictBase:
        batch, (pos, healthy, adjacency) = flat_entries(td, POSITION, STATUS, ADJACENCY)
        worlds, n = healthy.shape
        maps, seen, clock = self._state(td, worlds, n, pos.device)
        maps = mark_own(maps, pos, self.explore_radius, self.masks.to(pos.device))
        neighbour = neighbours(adjacency)
        labels = components(neighbour[0])
        seen = observe(seen, labels, clock, pos, healthy, self.comm_d2, self.size,
                       flat_optional(td, LINK_UP, batch))
        maps = component_or(maps, labels)
        action = local_actions(maps, seen, pos, healthy, labels, neighbour, self.radius)
        td.set(ACTION, action.reshape(*batch, n))
        td.set(MAP, maps.reshape(*batch, *maps.shape[1:]))
        td.set(SEEN, seen.reshape(*batch, n, n))
        td.set(CLOCK, clock.reshape(*batch, 1))
        return td

"""Grid helpers shared by the scripted policies: keys, moves, distance transforms, cell search.

Cells are ``(x, y)`` with flat index ``x * L + y``. A search ranks candidate cells by an integer
*key* ``cost * L^2 + flat index``, so that the smallest key is the cheapest cell and, among equal
costs, the lowest flat index (the tie-break of ``argmin`` over flat cells).
"""

from __future__ import annotations

import torch

from ergn_rl.envs.keys import ACTION, ADJACENCY, GROUP, LINK_UP, LOST, POSITION, STATUS, Action

#: optional bool ``[*B, N]``: the UAVs whose guided action is needed (the others get HOVER)
GUIDE_MASK = (GROUP, "guide_mask")
FORWARD, BACKWARD, LEFT, RIGHT, HOVER = (int(a) for a in Action)  # the environment's order
__all__ = ["ACTION", "ADJACENCY", "GUIDE_MASK", "LINK_UP", "LOST", "POSITION", "STATUS",
           "move_towards"]


def move_towards(position: torch.Tensor, target: torch.Tensor) -> torch.Tensor:
    """The action that shortens the larger of |dx|, |dy| (hover when on target).

    ``position``/``target``: int ``[..., 2]`` as (x, y) -> long actions ``[...]``.
    """
    dx, dy = (target - position).unbind(-1)
    along_x = (dx.abs() >= dy.abs()) & (dx != 0)
    action = torch.full_like(dx, HOVER)
    action = torch.where(dy > 0, FORWARD, torch.where(dy < 0, BACKWARD, action))
    return torch.where(along_x, torch.where(dx > 0, RIGHT, LEFT), action).long()


def flat_optional(td, key, batch):
    """``td``'s entry ``key`` with ``*B`` flattened (as :func:`flat_entries`), or ``None`` when
    absent (the fault processes' keys: only there when the process is on)."""
    value = td.get(key, None)
    return None if value is None else value.reshape(-1, *value.shape[len(batch):])


def flat_entries(td, *keys):
    """``td``'s entries with its batch ``*B`` flattened to one world dim ``W``.

    Returns ``(batch, tensors)``: ``*B`` and each entry as ``[W, ...]`` (e.g. ``[W, N, 2]``).
    """
    batch = td.get(STATUS).shape[:-1]
    return batch, [v.reshape(-1, *v.shape[len(batch):]) for v in map(td.get, keys)]


def _l1_rows(g: torch.Tensor, slope: int) -> torch.Tensor:
    """``out[..., k] = min_k' g[..., k'] + slope * |k - k'|`` along the last dim: two cummin
    sweeps (cummin is several times faster along the contiguous dim than across it)."""
    k = torch.arange(g.shape[-1], device=g.device, dtype=g.dtype) * slope
    forward = torch.cummin(g - k, -1).values
    forward += k
    backward = torch.cummin((g + k).flip(-1), -1).values.flip(-1)
    backward -= k
    return torch.minimum(forward, backward, out=forward)


def l1_transform(g: torch.Tensor, slope: int = 1) -> torch.Tensor:
    """Exact min-plus transform ``out[q] = min_c g[c] + slope * |q - c|_1`` of integer maps
    ``[G, A, B]`` (Manhattan is separable: a pass along B, then one along A), O(G A B).

    Returns the result **transposed**, contiguous ``[G, B, A]``: give ``[G, y, x]`` maps to get
    ``[G, x, y]`` ones, or read a ``[G, x, y]`` map's result at ``y * L + x``.
    """
    return _l1_rows(_l1_rows(g, slope).transpose(1, 2).contiguous(), slope)


def key_dtype(size: int) -> torch.dtype:
    """int32 where the keys of :func:`frontier_cells` fit (L <= 100), else int64."""
    return torch.int32 if 20 * size ** 4 < 2 ** 31 else torch.int64


def nearest_distance(position: torch.Tensor, present: torch.Tensor, size: int) -> torch.Tensor:
    """Manhattan distance from every cell to the nearest present UAV: O(G L^2).

    | arg        | shape          | meaning                               |
    |------------|----------------|---------------------------------------|
    | position   | int [G, N, 2]  | (x, y)                                |
    | present    | bool [G, N]    | the UAVs that count                   |
    | returns    | int [G, L, L]  | distance; ``>= 4 L`` where none count |
    """
    groups, cells = present.shape[0], size * size
    seed = torch.full((groups, cells + 1), 4 * size, dtype=key_dtype(size),
                      device=position.device)
    cell = torch.where(present, position[..., 1] * size + position[..., 0], cells)  # [y, x]
    seed.scatter_(1, cell, 0)
    return l1_transform(seed[:, :cells].reshape(groups, size, size))


def cell_xy(cell: torch.Tensor, size: int) -> torch.Tensor:
    """Flat indices ``[...]`` -> ``(x, y)`` long ``[..., 2]``."""
    return torch.stack([cell // size, cell % size], -1)


#: groups are transformed in blocks of about this many cells, whose buffers stay in the CPU
#: cache (a third faster at 32 worlds of 64 x 64 than one block)
BLOCK_CELLS = 2 ** 16


def frontier_cells(free, pos, healthy, group, where) -> torch.Tensor:
    """The frontier rule's target of each query, exactly and in O(G L^2 + R).

    Rule: among the ``free`` cells of its group, the least cost ``d + 4L * (d > d_min)``, ``d``
    the query's Manhattan distance, ``d_min`` the nearest healthy member's; ties to the lowest
    flat index. The cells with ``d == d_min`` (the query's Voronoi cells) come first, so the
    target is the lexicographic min of ``(d - d_min, d_min, index)`` when that excess is 0, else
    of ``(d, index)``: each a weighted distance transform read at the query's cell.

    | arg      | shape           | meaning                                           |
    |----------|-----------------|---------------------------------------------------|
    | free     | bool [G, L, L]  | the cells to explore (unexplored), per group      |
    | pos      | int [G, N, 2]   | member positions                                  |
    | healthy  | bool [G, N]     | the members that count for ``d_min``              |
    | group    | long [R]        | each query's group                                |
    | where    | long [R, 2]     | each query's cell (a healthy member's)            |
    | returns  | long [R, 2]     | target cell; ``where`` itself if none is free     |
    """
    size = free.shape[-1]
    block = max(1, BLOCK_CELLS // (size * size))
    if free.shape[0] <= block:
        key = _frontier_keys(free, pos, healthy, group, where)
    else:
        key = torch.empty_like(group)
        for start in range(0, free.shape[0], block):  # blocks of groups, for the cache
            rows = ((group >= start) & (group < start + block)).nonzero().squeeze(1)
            part = slice(start, start + block)
            key[rows] = _frontier_keys(free[part], pos[part], healthy[part], group[rows] - start,
                                       where[rows])
    return torch.where((key >= 0)[:, None], cell_xy(key, size), where)


def _frontier_keys(free, pos, healthy, group, where) -> torch.Tensor:
    """:func:`frontier_cells`' target flat index per query, -1 where no cell is free."""
    size = free.shape[-1]
    cells, big = size * size, 4 * size
    inf = 16 * size ** 4  # above every key (< 9 L^4), and inf + slope L stays in range
    index = torch.arange(cells, device=free.device, dtype=key_dtype(size)).view(size, size)
    at = where[:, 1] * size + where[:, 0]  # the transforms come out [G, y, x]
    nearest = nearest_distance(pos, healthy, size)
    owned = l1_transform(torch.where(free, (1 - big) * cells * nearest + index, inf), big * cells)
    key = owned.view(-1, cells)[group, at].long()
    lost = (key // cells // big != 0).nonzero().squeeze(1)  # no Voronoi cell is free
    if lost.numel():  # nearest free cell anywhere, for the groups of those queries only
        groups, sub = torch.unique(group[lost], return_inverse=True)
        anywhere = l1_transform(torch.where(free[groups], index, inf), cells)
        key[lost] = anywhere.view(-1, cells)[sub, at[lost]].long()
    return torch.where(key < inf, key % cells, -1)


def claim(gap: torch.Tensor, valid: torch.Tensor, labels: torch.Tensor | None = None,
          bound: int = 1 << 30):
    """Rescue claims: each target ``f`` goes to the claimant of least ``gap`` (lowest index on
    ties) among the valid ones of a component (``labels`` long ``[W, N]``; ``None``: one per
    world); each claimant picks its claimed target of least gap (lowest ``f`` on ties).

    ``gap``/``valid`` ``[W, N, F]`` (gaps ``< bound``) -> ``(victim [W, N] index into F,
    has_claim [W, N])``.
    """
    n = gap.shape[1]
    inf = bound * n
    key = torch.where(valid, gap * n + torch.arange(n, device=gap.device)[None, :, None], inf)
    if labels is None:
        best = key.amin(1, keepdim=True)
    else:
        index = labels[..., None].expand_as(key)
        best = torch.full_like(key, inf).scatter_reduce(1, index, key, "amin").gather(1, index)
    claims = valid & (key == best)
    victim = torch.where(claims, gap, inf).argmin(-1)
    return victim, claims.any(-1)

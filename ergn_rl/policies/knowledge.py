"""What each UAV knows under the communication model, for :mod:`ergn_rl.policies.local_frontier`.

Per UAV ``i`` (``W`` worlds flattened, ``N`` UAVs, ``L`` map size, ``M = ceil(L / 64)``):

| state  | dtype, shape         | meaning                                                        |
|--------|----------------------|----------------------------------------------------------------|
| map    | int64 [W, N, L, M]   | the cells ``i`` knows explored, bit ``y % 64`` of word          |
|        |                      | ``[x, y // 64]`` (8x smaller than a bool map at L = 64)         |
| seen   | int64 [W, N, N]      | ``i``'s latest record of UAV ``j``: ``(stamp * L^2 + cell)``   |
|        |                      | ``* 2 + healthy``, -1 when ``i`` never heard of ``j``          |
| clock  | int64 [W]            | steps since the reset (the stamp of this step's records)       |

Sharing is by connected component of ``("agents", "adjacency")`` (faulty UAVs included, as
the environment's adjacency includes them): every step, the maps of a component are OR-ed and
its records merged (the freshest record of each UAV wins), so information crosses any number of
hops within a step. Why not one hop per step: a step moves a UAV by one cell, while relaying a
message over a few radio hops takes milliseconds; and with the whole component sharing, all its
members know the same, so their Voronoi split and rescue claims agree (one-hop sharing would let
two members of a component chase the same cell or faulty UAV on different knowledge). It is an
upper bound of what one-hop sharing reaches, and still far from the full view (see the
``local_frontier`` and ``frontier`` rows of ``docs/benchmarks.md``).
"""

from __future__ import annotations

import torch

BITS = 64


def words(size: int) -> int:
    """Words per map row."""
    return -(-size // BITS)


def pack_rows(bits: torch.Tensor) -> torch.Tensor:
    """bool ``[..., L]`` -> int64 ``[..., ceil(L / 64)]`` (bit ``y % 64`` of word ``y // 64``)."""
    size = bits.shape[-1]
    pad = words(size) * BITS - size
    bits = torch.nn.functional.pad(bits.long(), (0, pad)).view(*bits.shape[:-1], -1, BITS)
    return (bits << torch.arange(BITS, device=bits.device)).sum(-1)


def unpack_rows(packed: torch.Tensor, size: int) -> torch.Tensor:
    """int64 ``[..., M]`` -> bool ``[..., L]`` (the inverse of :func:`pack_rows`)."""
    bits = (packed[..., None] >> torch.arange(BITS, device=packed.device)) & 1
    return bits.view(*packed.shape[:-1], -1)[..., :size].bool()


def row_masks(size: int, radius: int, device=None) -> torch.Tensor:
    """int64 ``[L, M]``: row ``y`` holds the cells ``y - radius .. y + radius`` of a map row."""
    y = torch.arange(size, device=device)
    return pack_rows((y[None, :] - y[:, None]).abs() <= radius)


def bit_at(maps: torch.Tensor, uav: torch.Tensor, cell: torch.Tensor) -> torch.Tensor:
    """Whether each ``cell`` (flat ``x * L + y``, any shape) is set in the map of flat UAV
    ``uav`` (``w * N + i``, broadcastable to ``cell``) of ``maps`` int64 ``[W, N, L, M]``."""
    size, m = maps.shape[-2:]
    word = (uav * size + cell // size) * m + (cell % size) // BITS
    return (maps.reshape(-1)[word] >> (cell % size % BITS)) & 1 == 1


def mark_own(maps, pos, radius: int, masks) -> torch.Tensor:
    """Set, in each UAV's own map, the square of ``radius`` around its cell (what it explored
    there: a UAV stands on cells it explored, as faulty UAVs do not move). Returns ``maps``."""
    w, n, size, m = maps.shape
    rows = maps.view(-1, m)
    uav = torch.arange(w * n, device=maps.device)
    x, y = pos.reshape(-1, 2).unbind(-1)
    for dx in range(-radius, radius + 1):  # one row of the square at a time (no collisions)
        row = x + dx
        ok = (row >= 0) & (row < size)
        index = uav * size + row.clamp(0, size - 1)
        rows[index] = rows[index] | torch.where(ok[:, None], masks[y], 0)
    return maps


def neighbours(adjacency: torch.Tensor):
    """Adjacency lists: ``(index [W, N, D] long, ok [W, N, D] bool)``, D the largest degree;
    the unused slots hold the UAV itself (harmless in a min over neighbours)."""
    w, n = adjacency.shape[:2]
    degree = adjacency.sum(-1).view(-1)
    index = torch.arange(n, device=adjacency.device)[None, :, None]
    index = index.expand(w, n, max(int(degree.max()), 1) if degree.numel() else 1).clone()
    ok = torch.zeros(index.shape, dtype=torch.bool, device=index.device)
    world, uav, other = adjacency.nonzero(as_tuple=True)  # sorted by (world, uav)
    row = world * n + uav
    slot = torch.arange(row.numel(), device=row.device) - (degree.cumsum(0) - degree)[row]
    index[world, uav, slot] = other
    ok[world, uav, slot] = True
    return index, ok


def components(neighbour: torch.Tensor) -> torch.Tensor:
    """Connected components from the lists of :func:`neighbours`: long ``[W, N]``, the lowest
    UAV index in each UAV's component. Min-label propagation with pointer jumping."""
    w, n, d = neighbour.shape
    labels = torch.arange(n, device=neighbour.device).expand(w, n)
    flat = neighbour.reshape(w, -1)
    while True:
        near = torch.gather(labels, 1, flat).view(w, n, d).amin(-1)
        new = torch.minimum(labels, near)
        new = torch.gather(new, 1, new)
        if torch.equal(new, labels):
            return labels
        labels = new


def component_or(maps: torch.Tensor, labels: torch.Tensor) -> torch.Tensor:
    """OR of the maps of each component, given to each member: a segmented Hillis-Steele scan
    over the UAVs sorted by component (``log2`` of the largest component rounds)."""
    w, n = labels.shape
    flat = maps.view(w, n, -1)
    order = torch.argsort(labels * n + torch.arange(n, device=labels.device), dim=1)
    lab = torch.gather(labels, 1, order)
    x = torch.gather(flat, 1, order[..., None].expand_as(flat))
    largest = int(torch.zeros_like(labels).scatter_add_(1, labels, torch.ones_like(labels)).max())
    if largest == 1:
        return maps
    shift = 1
    while shift < largest:
        same = (lab[:, shift:] == lab[:, :-shift])[..., None]
        x = torch.cat([x[:, :shift], x[:, shift:] | torch.where(same, x[:, :-shift], 0)], 1)
        shift *= 2
    last = torch.searchsorted(lab.contiguous(), lab.contiguous(), right=True) - 1
    full = torch.gather(x, 1, last[..., None].expand_as(x))
    out = torch.empty_like(flat).scatter_(1, order[..., None].expand_as(flat), full)
    return out.view_as(maps)


def component_max(seen: torch.Tensor, labels: torch.Tensor) -> torch.Tensor:
    """Elementwise max of the rows of ``seen`` ``[W, N, N]`` over each component."""
    index = labels[..., None].expand_as(seen)
    merged = torch.full_like(seen, -1).scatter_reduce(1, index, seen, "amax")
    return torch.gather(merged, 1, index)


def record(clock: torch.Tensor, cell: torch.Tensor, healthy: torch.Tensor, cells: int):
    """Record keys ``(stamp * cells + cell) * 2 + healthy``; ``clock`` broadcastable to cell."""
    return (clock * cells + cell) * 2 + healthy.long()


def observe(seen, labels, clock, pos, healthy, comm_d2: int, size: int, link_up=None):
    """This step's records: exact ones for the members of each UAV's component; and a faulty
    UAV recorded at a cell within comm range of ``i`` that ``i`` does not hear although their
    link is up (``link_up`` bool ``[W, N, N]``, None: every link up) must have been rescued
    (faulty UAVs do not move) or be lost, so ``i`` records it healthy there (nobody to rescue).
    Over a link that is down ``i`` learns nothing. Then merge."""
    cells = size * size
    cell = pos[..., 0] * size + pos[..., 1]  # [W, N]
    same = labels[:, :, None] == labels[:, None, :]
    seen = torch.where(same, record(clock[:, None], cell, healthy, cells)[:, None, :], seen)
    w, i, j = (((seen & 1) == 0) & ~same).nonzero(as_tuple=True)  # stale faults (-1 is odd)
    at = (seen[w, i, j] >> 1) % cells
    gap = torch.stack([at // size, at % size], -1) - pos[w, i]
    gone = (gap * gap).sum(-1) <= comm_d2
    if link_up is not None:
        gone &= link_up[w, i, j]
    w, i, j, at = w[gone], i[gone], j[gone], at[gone]
    seen[w, i, j] = record(clock[w], at, torch.ones_like(at, dtype=torch.bool), cells)
    return component_max(seen, labels)

"""The per-UAV local observation: precomputed lookup tables and a vectorised builder.

Layout of one UAV's observation (float32), in this order; ``b = position_bits`` (by default
``ceil(log2 L)``, at least 1), ``v = view_radius``, ``R = sense_radius``, ``N = uavs``.
Four switches change it: ``near_offsets`` (the neighbour buckets), ``frontier_sensors``,
``beacon_radius`` and ``unexplored_beacon_radius`` (present or absent);
:func:`observation_layout` gives the index ranges.

==============  ======================  =========================================================
feature         length (defaults)       content
==============  ======================  =========================================================
energy          1                       ``energy / max(energy_init[1], rescue_energy)``
status          1                       1 healthy, 0 faulty
x bits          b (5)                   x in binary, most significant bit first, 0/1
y bits          b (5)                   y in binary, most significant bit first, 0/1
patch           (2v+1)^2 (9)            explored map around the UAV at offset ``(dx, dy)``,
                                        index ``(dx+v)*(2v+1) + (dy+v)``: 1 explored,
                                        0 unexplored, -1 off the map
healthy nbrs    17 (9 when              healthy *other* UAVs within ``comm_range``, divided by N.
                near_offsets is         ``near_offsets = true``: 9 *near* counts at the exact
                false)                  offset ``(dx+1)*3 + (dy+1)`` when ``max(|dx|, |dy|) <=
                                        1`` (4 = same cell: the cells a rescue can reach are 1,
                                        3, 4, 5, 7), then 8 *far* counts by direction
                                        ``(sign(dx), sign(dy))`` for the others, in the order of
                                        ``FAR_DIRECTIONS``. ``near_offsets = false``: 9 counts by
                                        ``(sign(dx)+1)*3 + (sign(dy)+1)`` (4 = same cell)
faulty nbrs     17 (9)                  the same for faulty other UAVs
frontier        4 (0 when               fraction of unexplored cells in 4 rectangles of reach R,
                frontier_sensors        clipped to the map (0 when empty; all 0 when R = 0):
                is false)               north ``x-R..x+R, y+1..y+R``; south ``x-R..x+R,
                                        y-R..y-1``; west ``x-R..x-1, y-R..y+R``; east
                                        ``x+1..x+R, y-R..y+R``
beacons         6 (0 when               with ``beacon_radius = Rb > 0``: the offset to the nearest
                beacon_radius = 0)      healthy other UAV within Euclidean distance ``Rb`` as
                                        ``dx / Rb, dy / Rb`` and 1 (found), else ``0, 0, 0``;
                                        then the same for the nearest faulty other UAV (ties:
                                        the lower index)
unexplored      3 (0 when               with ``unexplored_beacon_radius = Ru > 0``: the offset to
                unexplored_beacon_      the nearest unexplored cell within Euclidean distance
                radius = 0)             ``Ru`` as ``dx / Ru, dy / Ru`` and 1 (found), else
                                        ``0, 0, 0`` (ties: the lower cell index ``x * L + y``)
==============  ======================  =========================================================

The beacons reach past ``comm_range``: a faulty UAV out of everyone's communication range is
otherwise invisible, so a swarm cannot learn to return to the UAVs it lost (the frontier explorer,
which sees the whole map, rescues most of its faults that way). The unexplored beacon reads the
same shared explored map as the patch and the frontier (sensing, so broken links and losses do not
change it): where the frontier's fractions say little (few cells left), it points at the nearest
cell still to explore.

``dx``/``dy`` are the other UAV's (or the cell's) coordinates minus this UAV's. North is ``y + 1``
(action 0). The frontier reads a summed-area table of the unexplored map that the environment
keeps up to date incrementally (:func:`sat_from_explored` builds it from scratch); without the
frontier features there is no table.

Everything that depends only on a UAV's cell ``c = x * L + y`` is a precomputed table indexed
by ``c``; the pairwise neighbour buckets use a table indexed by the relative position.
"""

from __future__ import annotations

import torch

from .config import EnvConfig, observation_layout

__all__ = ["ObservationTables", "ObservationBuilder", "sat_from_explored", "observation_layout"]

NEAR = 9  # exact offsets with max(|dx|, |dy|) <= 1
#: (sign(dx), sign(dy)) of the 8 far buckets, in order (SW, W, NW, S, N, SE, E, NE)
FAR_DIRECTIONS = [(sx, sy) for sx in (-1, 0, 1) for sy in (-1, 0, 1) if (sx, sy) != (0, 0)]
RESCUER = 64  # pair-code bit: j is healthy (after spending) and within rescue_range of i


def sat_from_explored(explored: torch.Tensor) -> torch.Tensor:
    """Summed-area table of the *unexplored* cells: ``[W, L, L]`` bool -> ``[W, L+1, L+1]`` float.

    ``S[w, X, Y]`` = number of unexplored cells ``(x, y)`` with ``x < X`` and ``y < Y``. Values are
    integers (exact in float32 up to 2**24 cells).
    """
    w, size, _ = explored.shape
    sat = torch.zeros(w, size + 1, size + 1, dtype=torch.float32, device=explored.device)
    sat[:, 1:, 1:] = (~explored).to(torch.float32).cumsum(1).cumsum(2)
    return sat


def cell_coords(size: int) -> tuple[torch.Tensor, torch.Tensor]:
    """x and y of every cell ``c = x * size + y``."""
    coords = torch.arange(size)
    return coords.repeat_interleave(size), coords.repeat(size)


def square_offsets(radius: int) -> tuple[torch.Tensor, torch.Tensor]:
    """``(dx, dy)`` of the ``(2r+1)^2`` cells of a square, dx-major."""
    off = torch.arange(-radius, radius + 1)
    return off.repeat_interleave(2 * radius + 1), off.repeat(2 * radius + 1)


def position_code(xs: torch.Tensor, ys: torch.Tensor, bits: int) -> torch.Tensor:
    """``[C, 2b]`` float32: x then y of every cell in binary, most significant bit first."""
    shifts = torch.arange(bits - 1, -1, -1)
    return torch.cat([(xs[:, None] >> shifts) & 1, (ys[:, None] >> shifts) & 1], 1).float()


def patch_index(xs: torch.Tensor, ys: torch.Tensor, size: int, radius: int) -> torch.Tensor:
    """``[C, (2r+1)^2]`` int64: map index of each patch cell, ``L*L`` (the off-map marker) for
    cells off the map."""
    dx, dy = square_offsets(radius)
    px, py = xs[:, None] + dx, ys[:, None] + dy
    on = (px >= 0) & (px < size) & (py >= 0) & (py < size)
    return torch.where(on, px * size + py, size * size)


def frontier_tables(xs: torch.Tensor, ys: torch.Tensor, size: int, reach: int):
    """The four frontier rectangles of every cell as summed-area-table queries.

    Returns ``corners`` ``[C, 12]`` int64 (flat indices ``X * (L+1) + Y`` of the 12 distinct
    corner points of the 4 half-open rectangles ``[x0, x1) x [y0, y1)``, clipped to ``[0, L]``),
    ``sign`` ``[12, 4]`` float32 (inclusion-exclusion: ``count = values @ sign``) and
    ``inv_area`` ``[C, 4]`` float32 (``1 / area``, 0 for an empty rectangle).
    """
    def clip(t):
        return t.clamp(0, size)

    px_ = {"lo": clip(xs - reach), "mid": xs, "next": clip(xs + 1), "hi": clip(xs + reach + 1)}
    py_ = {"lo": clip(ys - reach), "mid": ys, "next": clip(ys + 1), "hi": clip(ys + reach + 1)}
    rects = [  # (x0, x1, y0, y1) by name, in the order north, south, west, east
        ("lo", "hi", "next", "hi"),
        ("lo", "hi", "lo", "mid"),
        ("lo", "mid", "lo", "hi"),
        ("next", "hi", "lo", "hi"),
    ]
    points: list[tuple[str, str]] = []
    sign = torch.zeros(12, 4)
    for k, (x0, x1, y0, y1) in enumerate(rects):
        for (px, py), sg in (((x1, y1), 1.0), ((x0, y1), -1.0), ((x1, y0), -1.0),
                             ((x0, y0), 1.0)):
            if (px, py) not in points:
                points.append((px, py))
            sign[points.index((px, py)), k] += sg
    assert len(points) == 12
    corners = torch.stack([px_[a] * (size + 1) + py_[b] for a, b in points], 1)
    area = torch.stack([(px_[x1] - px_[x0]) * (py_[y1] - py_[y0]) for x0, x1, y0, y1 in rects],
                       1).to(torch.float64)
    inv_area = torch.where(area > 0, 1.0 / area.clamp_min(1.0), 0.0).to(torch.float32)
    return corners, sign, inv_area


def pair_code_table(size: int, comm_d2: int, rescue_d2: int, near_offsets: bool,
                    link_down: bool = False) -> torch.Tensor:
    """``[2 * (2L-1)^2]`` uint8 pair codes indexed by the relative position of j seen from i,
    ``rel = (dx + L-1) * (2L-1) + (dy + L-1)``, plus ``(2L-1)^2`` when j cannot rescue.

    ``link_down``: the codes of a pair whose link is down: only a neighbour at most one cell
    away in x and in y (*sensed*) keeps its bucket; the ``RESCUER`` bit is kept (a rescue is
    contact, not communication).

    Within ``comm_range`` the code is j's neighbour bucket: with ``near_offsets`` the exact
    offset ``(dx+1)*3 + (dy+1)`` when ``max(|dx|, |dy|) <= 1``, else ``NEAR`` + the far direction
    of ``(sign(dx), sign(dy))`` (0..16); without, ``(sign(dx)+1)*3 + (sign(dy)+1)`` (0..8).
    Beyond ``comm_range`` it is the bucket count (34, or 18): *not a neighbour*. The first half
    adds ``RESCUER`` where j is within ``rescue_range``.
    """
    span = 2 * size - 1
    rx = torch.arange(span).repeat_interleave(span) - (size - 1)
    ry = torch.arange(span).repeat(span) - (size - 1)
    d2 = rx * rx + ry * ry
    sign9 = (rx.sign() + 1) * 3 + (ry.sign() + 1)  # 0..8, 4 = same cell
    if near_offsets:
        far = NEAR + sign9 - (sign9 > 4).long()  # the 8 non-zero directions -> NEAR..NEAR+7
        near_cell = (rx.abs() <= 1) & (ry.abs() <= 1)
        direction = torch.where(near_cell, (rx + 1) * 3 + (ry + 1), far)
        not_neighbour = 2 * (NEAR + len(FAR_DIRECTIONS))
    else:
        direction, not_neighbour = sign9, 2 * 9
    direction = torch.where(d2 <= comm_d2, direction, not_neighbour)
    if link_down:
        direction = torch.where((rx.abs() <= 1) & (ry.abs() <= 1), direction, not_neighbour)
    near = d2 <= rescue_d2
    return torch.cat([direction + RESCUER * near, direction]).to(torch.uint8)


def extend_pair_table(table: torch.Tensor, half: int, down: torch.Tensor, none) -> torch.Tensor:
    """The ``[12 * half]`` table of an env with lost UAVs or broken links, from a ``[2 * half]``
    table indexed by ``rel`` (:func:`pair_code_table` or the beacon keys): ``rel`` as is, then
    ``+ 2 half`` for a pair whose link is down (``down``), then ``none`` for every ``rel`` shifted
    by ``4 half`` or ``8 half`` (one or both UAVs lost)."""
    return torch.cat([table, down, torch.full((8 * half,), none, dtype=table.dtype)])


def beacon_tables(size: int, n_uavs: int, radius: int):
    """Lookup tables of the beacons, indexed like :func:`pair_code_table` (both halves alike).

    Returns ``key`` ``[2 * (2L-1)^2]`` (int32, or int64 when needed): ``d2 << shift`` for a
    relative position at squared distance ``d2 <= radius**2``, else ``none`` (above every such
    key), with ``2**shift >= N``: ``key | j`` orders the UAVs j by distance, then index, and its
    low ``shift`` bits give j back (0 when nothing is in reach). ``values`` ``[4 * (2L-1)^2, 3]``
    float32: ``(dx / radius, dy / radius, 1)`` for a UAV in reach, then the same multiplied by 0
    (the found flag) for the other half, indexed ``+ 2 * (2L-1)^2``.
    """
    span = 2 * size - 1
    rx = torch.arange(span).repeat_interleave(span) - (size - 1)
    ry = torch.arange(span).repeat(span) - (size - 1)
    d2 = rx * rx + ry * ry
    reach = min(radius * radius, 2 * (size - 1) ** 2)  # no squared distance on the map is larger
    shift = max(1, (n_uavs - 1).bit_length())
    none = (reach + 1) << shift
    dtype = torch.int32 if none < 2**31 else torch.int64
    key = torch.where(d2 <= reach, d2 << shift, none).to(dtype)
    offset = torch.stack([rx, ry], 1).to(torch.float32).mul(1.0 / radius)
    found = torch.cat([offset, torch.ones(span * span, 1)], 1)
    values = torch.cat([found, found, found * False, found * False])
    return torch.cat([key, key]), values, none, shift


def unexplored_tables(xs: torch.Tensor, ys: torch.Tensor, size: int, radius: int):
    """Lookup tables of the unexplored beacon (reach ``radius``), for the cells ``c = x * L + y``.

    The ``K`` offsets ``(dx, dy)`` within ``radius`` that fit on the map are ranked by
    ``(dx^2 + dy^2, dx, dy)``; for one UAV cell that is the order of the cells by distance, then
    by index (a cell's index grows with its x, then its y). Returns ``rank`` ``[C, C]`` (int16, or
    int32 when needed): ``rank[u, c]`` the rank of cell c's offset from cell u, ``K`` (none) when
    c is out of reach; ``values`` ``[K + 1, 3]`` float32: ``(dx / radius, dy / radius, 1)`` by
    rank, then ``(0, 0, 0)``.
    """
    reach = min(radius, size - 1)
    ox, oy = square_offsets(reach)
    d2 = ox * ox + oy * oy
    keep = d2 <= radius * radius
    ox, oy, d2 = ox[keep], oy[keep], d2[keep]
    span = 2 * size - 1
    order = torch.argsort((d2 * span + ox + size - 1) * span + oy + size - 1)  # distinct keys
    k = order.numel()
    dtype = torch.int16 if k < 2**15 else torch.int32
    rel_rank = torch.full((span * span,), k, dtype=dtype)
    rel_rank[(ox[order] + size - 1) * span + oy[order] + size - 1] = torch.arange(k).to(dtype)
    u = (xs * span + ys).to(torch.int32)
    rel = u.unsqueeze(0) - u.unsqueeze(1) + ((size - 1) * span + size - 1)  # [C(u), C(c)]
    rank = rel_rank.index_select(0, rel.view(-1)).view(rel.shape)
    offset = torch.stack([ox[order], oy[order]], 1).to(torch.float64).div(radius)
    values = torch.cat([torch.cat([offset, torch.ones(k, 1, dtype=torch.float64)], 1),
                        torch.zeros(1, 3, dtype=torch.float64)]).to(torch.float32)
    return rank, values


class ObservationTables:
    """Lookup tables of the observation, built once per configuration, on ``device``.

    Map indices are local to a world whose explored map is stored as ``L*L + 1`` int8 values:
    the cells (``0`` unexplored, ``1`` explored) and one off-map marker (``-1``) at index ``L*L``.
    ``frontier`` is True when the frontier features are computed (a summed-area table is kept):
    ``frontier_sensors`` on and ``sense_radius > 0``.
    """

    def __init__(self, cfg: EnvConfig, device: torch.device):
        size = cfg.size
        self.size = size
        self.n_uavs = cfg.uavs
        self.energy_scale = 1.0 / cfg.energy_norm
        self.layout = {name: (a, b) for name, a, b in observation_layout(cfg)}
        self.obs_dim = cfg.obs_dim
        lo, hi = self.layout["healthy_neighbours"]
        self.per_status = hi - lo  # 17, or 9 without near offsets
        self.n_buckets = 2 * self.per_status
        self.not_neighbour = self.n_buckets  # bucket of non-neighbours (and of a UAV with itself)
        xs, ys = cell_coords(size)
        self.pos_bits = position_code(xs, ys, cfg.bits).to(device)  # [C, 2b]
        self.patch_idx = patch_index(xs, ys, size, cfg.view_radius).to(device)  # [C, P]
        self.frontier = cfg.frontier_sensors and cfg.sense_radius > 0
        self.sat_stride = (size + 1) ** 2
        if self.frontier:
            corners, sign, inv_area = frontier_tables(xs, ys, size, cfg.sense_radius)
            self.frontier_corners = corners.to(device)  # [C, 12]
            self.frontier_sign = sign.to(device)  # [12, 4]
            self.frontier_inv_area = inv_area.to(device)  # [C, 4]
        self._pair_tables(cfg, xs, ys, device)
        if cfg.beacon_radius > 0:
            key, values, none, shift = beacon_tables(size, cfg.uavs, cfg.beacon_radius)
            if self.extended:  # beacons do not need the link; a lost UAV sends none
                key = extend_pair_table(key, self.rel_span, down=key, none=none)
            self.beacon_key, self.beacon_values = key.to(device), values.to(device)
            self.beacon_j_mask = (1 << shift) - 1
            self.beacon_none = none
        if cfg.unexplored_beacon_radius > 0:
            rank, values = unexplored_tables(xs, ys, size, cfg.unexplored_beacon_radius)
            self.unexplored_rank, self.unexplored_values = rank.to(device), values.to(device)
            self.unexplored_none = values.shape[0] - 1  # the rank of "out of reach"

    def _pair_tables(self, cfg: EnvConfig, xs, ys, device) -> None:
        """The pair codes (:func:`pair_code_table`) are read at ``rel = u_j - u_i + rel_const``
        (``+ rel_span`` when j cannot rescue), ``u = x * (2L-1) + y``. ``pair_keys[c]`` is
        ``(u, u + rel_const, u + rel_const + rel_span)`` ``[C, 3]`` int32: one lookup per UAV
        gives its key as i and both of its keys as j."""
        span = 2 * cfg.size - 1
        self.rel_span = span * span
        self.rel_const = (cfg.size - 1) * span + (cfg.size - 1)
        u = xs * span + ys
        keys = torch.stack([u, u + self.rel_const, u + self.rel_const + self.rel_span], 1)
        self.pair_keys = keys.to(torch.int32).to(device)
        code = pair_code_table(cfg.size, cfg.comm_d2, cfg.rescue_d2, cfg.near_offsets)
        # lost UAVs and broken links: regions of the tables read at shifted ``rel`` (see
        # :meth:`ObservationBuilder.pair_codes`)
        self.extended = cfg.losses_on or cfg.link_drops_on
        self.link_shift, self.lost_shift = 2 * self.rel_span, 4 * self.rel_span
        if self.extended:
            code = extend_pair_table(code, self.rel_span, down=pair_code_table(
                cfg.size, cfg.comm_d2, cfg.rescue_d2, cfg.near_offsets, link_down=True),
                none=self.not_neighbour)
        self.pair_code = code.to(device)


class ObservationBuilder:
    """Pair codes and observations of ``n_worlds`` worlds, with preallocated scratch buffers.

    Only the returned tensors are fresh; everything else is reused between calls.
    """

    def __init__(self, tables: ObservationTables, n_worlds: int, device: torch.device):
        self.t = t = tables
        self.W, self.N = n_worlds, t.n_uavs
        m, n = self.W * self.N, self.N
        lay = t.layout
        self.p = lay["patch"][1] - lay["patch"][0]
        self.c0 = lay["healthy_neighbours"][0]
        self.f0 = lay["frontier"][0] if "frontier" in lay else None
        self.b0 = lay["beacons"][0] if "beacons" in lay else None
        self.u0 = lay["unexplored"][0] if "unexplored" in lay else None
        i64 = torch.int64
        self.rel = torch.empty(self.W, n, n, dtype=torch.int32, device=device)
        self.code8 = torch.empty(m * n, dtype=torch.uint8, device=device)
        self.code = torch.empty(m, n, dtype=i64, device=device)
        self.ones = torch.full((m, n), 1.0 / n, dtype=torch.float32, device=device)
        if self.b0 is not None:
            self.j_index = torch.arange(n, dtype=t.beacon_key.dtype, device=device)
        if self.u0 is not None:
            c = t.size * t.size
            self.u_rank = torch.empty(m, c, dtype=t.unexplored_rank.dtype, device=device)
            self.u_floor = torch.empty(self.W, c, dtype=self.u_rank.dtype, device=device)
        self.sat_w = t.sat_stride

    def pair_codes(self, cell: torch.Tensor, rescuer: torch.Tensor | None, lost=None,
                   link_up=None) -> torch.Tensor:
        """Pair codes ``[W*N*N]`` uint8 (row i, column j) for UAVs on ``cell`` (``[W*N]``):
        neighbour bucket or ``not_neighbour``, plus RESCUER where j is a ``rescuer`` (``[W*N]``
        bool, None: nobody) within rescue_range. Diagonal: ``not_neighbour``.

        With the extended tables (lost UAVs or broken links on): ``lost`` ``[W*N]`` bool moves
        a lost UAV's keys by ``lost_shift`` (so its row and column read ``not_neighbour``), and
        ``link_up`` ``[W, N, N]`` bool moves a pair whose link is down by ``link_shift`` (only
        the sensed near offsets and the RESCUER bit stay).
        """
        t, W, N = self.t, self.W, self.N
        keys = t.pair_keys.index_select(0, cell).view(W, N, 3)
        ui = keys[..., 0]
        if rescuer is None:
            uj = keys[..., 2]
        else:
            uj = torch.where(rescuer.view(W, N), keys[..., 1], keys[..., 2])
        if lost is not None:
            shift = lost.view(W, N).to(torch.int32).mul_(t.lost_shift)
            ui, uj = ui - shift, uj + shift
        torch.sub(uj.unsqueeze(1), ui.unsqueeze(2), out=self.rel)
        if link_up is not None:
            torch.add(self.rel, ~link_up, alpha=t.link_shift, out=self.rel)
        code = torch.index_select(t.pair_code, 0, self.rel.view(-1), out=self.code8)
        code.view(W, N, N).diagonal(dim1=1, dim2=2).fill_(t.not_neighbour)
        return code

    def buckets(self, code: torch.Tensor, status: torch.Tensor) -> torch.Tensor:
        """Neighbour buckets ``[W*N*N]`` uint8 from pair codes: bucket + ``per_status`` when j is
        faulty (``0 .. n_buckets-1``), ``not_neighbour`` (= ``n_buckets``) for non-neighbours
        (a fresh tensor)."""
        t, W, N = self.t, self.W, self.N
        b = code & (RESCUER - 1)
        faulty = (~status).view(W, 1, N).to(torch.uint8).mul_(t.per_status)
        b.view(W, N, N).add_(faulty)
        return b.clamp_max_(t.not_neighbour)  # e.g. 34 + 17 -> 34

    def _fresh(self, m: int, device) -> tuple[torch.Tensor, torch.Tensor]:
        """A fresh observation ``[m, D]`` (contiguous) and the view of its neighbour counts
        ``[m, n_buckets + 1]``. The extra last column of the counts, where non-neighbours are
        counted, is the next feature's first column, or the next row's energy (the last row's
        is one spare element at the end of the storage): the counts must be written first."""
        t = self.t
        d = t.obs_dim
        flat = torch.empty(m * d + 1, dtype=torch.float32, device=device)
        counts = flat.as_strided((m, t.n_buckets + 1), (d, 1), self.c0)
        return flat[: m * d].view(m, d), counts

    def build(self, cell, energy, status, bucket, cell_map, sat):
        """The observation ``[W*N, D]`` float32 (a fresh tensor).

        ``cell`` / ``energy`` / ``status``: flat ``[W*N]``; ``bucket``: ``[W*N*N]`` uint8
        neighbour buckets (``0 .. n_buckets``, see :meth:`buckets`); ``cell_map``:
        ``[W, L*L+1]`` int8 (the patch and the unexplored beacon read it); ``sat``:
        ``[W, L+1, L+1]`` summed-area tables (read only when ``tables.frontier``).
        """
        t, W, N, m, p = self.t, self.W, self.N, cell.shape[0], self.p
        obs, counts = self._fresh(m, cell.device)
        # neighbour counts first: their dump column is overwritten by what follows
        counts.zero_()
        self.code.copy_(bucket.view(m, N))
        counts.scatter_add_(1, self.code, self.ones)
        torch.mul(energy, t.energy_scale, out=obs[:, 0])
        obs[:, 1].copy_(status)
        b = self.c0 - p
        torch.index_select(t.pos_bits, 0, cell, out=obs[:, 2:b])
        pidx = t.patch_idx.index_select(0, cell).view(W, N * p)
        obs[:, b: self.c0].copy_(torch.gather(cell_map, 1, pidx).view(m, p))
        if self.f0 is not None:
            self._frontier(obs[:, self.f0: self.f0 + 4], cell, sat)
        if self.b0 is not None:
            self._beacons(obs[:, self.b0: self.b0 + 6], status)
        if self.u0 is not None:
            self._unexplored(obs[:, self.u0: self.u0 + 3], cell, cell_map)
        return obs

    def _frontier(self, out: torch.Tensor, cell: torch.Tensor, sat: torch.Tensor) -> None:
        """Write the 4 frontier fractions of the UAVs on ``cell`` into ``out`` ``[W*N, 4]``
        (zeros when ``sense_radius`` is 0)."""
        t, W, N = self.t, self.W, self.N
        if not t.frontier:
            out.zero_()
            return
        corners = t.frontier_corners.index_select(0, cell).view(W, N * 12)
        vals = torch.gather(sat.view(W, self.sat_w), 1, corners).view(W * N, 12)
        torch.mul(torch.mm(vals, t.frontier_sign), t.frontier_inv_area.index_select(0, cell),
                  out=out)

    def _beacons(self, out: torch.Tensor, status: torch.Tensor) -> None:
        """Write the beacons into ``out`` ``[W*N, 6]``: offset / Rb and a found flag to the
        nearest healthy, then the nearest faulty, other UAV within ``beacon_radius`` (zeros when
        there is none; ties: the lower index).

        Reads the relative-position keys ``self.rel`` of the last :meth:`pair_codes` call, which
        must have been for the same cells. Per pair ``key = d2 << shift | j`` (see
        :func:`beacon_tables`; ``none`` out of reach and for oneself): the minimum over the j of
        one status is the nearest UAV of that status, ``j`` its low bits. With the extended
        tables a lost UAV's pairs read ``none`` (it neither sends nor receives a beacon) and a
        pair whose link is down reads as if it were up.
        """
        t, W, N = self.t, self.W, self.N
        key = t.beacon_key.index_select(0, self.rel.view(-1)).view(W, N, N).add_(self.j_index)
        key.diagonal(dim1=1, dim2=2).fill_(t.beacon_none)
        slot = (~status).to(torch.int64).view(W, 1, N).expand(W, N, N)  # j: 0 healthy, 1 faulty
        best = torch.full((W, N, 2), t.beacon_none, dtype=key.dtype, device=key.device)
        best.scatter_reduce_(2, slot, key, reduce="amin")  # [W, N(i), (healthy, faulty)]
        lost = best >= t.beacon_none
        j = best.bitwise_and_(t.beacon_j_mask).to(torch.int64)  # 0 when nothing is in reach
        rel = torch.gather(self.rel, 2, j).view(W * N, 2)
        if t.extended:  # back to the first region (only found UAVs' offsets are read)
            rel = rel.remainder(2 * t.rel_span)
        row = torch.add(rel, lost.view(W * N, 2), alpha=2 * t.rel_span)
        values = t.beacon_values.index_select(0, row.view(-1)).view(W * N, 2, 3)
        out.view(W * N, 2, 3).copy_(values)

    def _unexplored(self, out: torch.Tensor, cell: torch.Tensor, cell_map: torch.Tensor) -> None:
        """Write the unexplored beacon into ``out`` ``[W*N, 3]``: offset / Ru and a found flag to
        the nearest unexplored cell within ``unexplored_beacon_radius`` of each UAV on ``cell``
        (``[W*N]``), read from ``cell_map`` ``[W, L*L+1]`` (zeros when there is none; ties: the
        lower cell index). Of the ranks ``[W, N, L*L]`` of every cell seen from each UAV, those of
        the explored cells are raised to ``none`` (a maximum with ``none`` times the map's 0/1:
        every rank is at most ``none``); the minimum over the cells is the rank of the nearest
        unexplored one (unique: one rank per offset)."""
        t, W, N = self.t, self.W, self.N
        c = self.u_floor.shape[1]
        rank = torch.index_select(t.unexplored_rank, 0, cell, out=self.u_rank).view(W, N, c)
        floor = self.u_floor.copy_(cell_map[:, :c]).mul_(t.unexplored_none)  # [W, L*L]
        torch.maximum(rank, floor.unsqueeze(1), out=rank)
        best = rank.view(W * N, c).amin(1).to(torch.int64)  # [W*N]
        torch.index_select(t.unexplored_values, 0, best, out=out)

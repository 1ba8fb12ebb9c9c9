"""The per-UAV local observation: precomputed lookup tables and a vectorised builder.

Layout of one UAV's observation (float32), in this order; ``b = ceil(log2 L)`` (at least 1),
``v = view_radius``, ``R = sense_radius``, ``N = uavs``:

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
healthy nbrs    9                       healthy *other* UAVs within ``comm_range``, counted at
                                        ``(sign(dx)+1)*3 + (sign(dy)+1)``, divided by N
faulty nbrs     9                       the same for faulty other UAVs
frontier        4                       fraction of unexplored cells in 4 rectangles of reach R,
                                        clipped to the map (0 when empty): north ``x-R..x+R,
                                        y+1..y+R``; south ``x-R..x+R, y-R..y-1``; west
                                        ``x-R..x-1, y-R..y+R``; east ``x+1..x+R, y-R..y+R``
==============  ======================  =========================================================

``dx``/``dy`` are the other UAV's (or the cell's) coordinates minus this UAV's. North is ``y + 1``
(action 0). The frontier reads a summed-area table of the unexplored map that the environment
keeps up to date incrementally (:func:`sat_from_explored` builds it from scratch).

Everything that depends only on a UAV's cell ``c = x * L + y`` is a precomputed table indexed
by ``c``; the pairwise neighbour buckets use a table indexed by the relative position.
"""

from __future__ import annotations

import torch

from .config import EnvConfig, position_bits

__all__ = ["ObservationTables", "ObservationBuilder", "sat_from_explored", "observation_layout"]

N_BUCKETS = 18  # 9 directions x {healthy, faulty}
NOT_NEIGHBOUR = 22  # pair code of non-neighbours (and of a UAV with itself)


def observation_layout(cfg: EnvConfig) -> list[tuple[str, int, int]]:
    """``[(name, start, stop), ...]`` index ranges of the observation for ``cfg``."""
    b = position_bits(cfg.size)
    p = (2 * cfg.view_radius + 1) ** 2
    parts = [("energy", 1), ("status", 1), ("x_bits", b), ("y_bits", b), ("patch", p),
             ("healthy_neighbours", 9), ("faulty_neighbours", 9), ("frontier", 4)]
    out, start = [], 0
    for name, n in parts:
        out.append((name, start, start + n))
        start += n
    return out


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


class ObservationTables:
    """Lookup tables of the observation, built once per configuration, on ``device``.

    Map indices are local to a world whose explored map is stored as ``L*L + 1`` int8 values:
    the cells (``0`` unexplored, ``1`` explored) and one off-map marker (``-1``) at index ``L*L``.
    """

    def __init__(self, cfg: EnvConfig, device: torch.device):
        size = cfg.size
        n_cells = size * size
        self.size = size
        self.n_uavs = cfg.uavs
        self.energy_scale = 1.0 / cfg.energy_norm
        self.layout = {name: (a, b) for name, a, b in observation_layout(cfg)}
        self.obs_dim = cfg.obs_dim
        bits = position_bits(size)
        xs, ys = cell_coords(size)
        shifts = torch.arange(bits - 1, -1, -1)
        xb = (xs[:, None] >> shifts) & 1
        yb = (ys[:, None] >> shifts) & 1
        self.pos_bits = torch.cat([xb, yb], 1).to(torch.float32).to(device)  # [C, 2b]

        # explored patch: target cell per offset, off-map entries -> the marker (value -1)
        dx, dy = square_offsets(cfg.view_radius)
        px, py = xs[:, None] + dx, ys[:, None] + dy
        on = (px >= 0) & (px < size) & (py >= 0) & (py < size)
        self.patch_idx = torch.where(on, px * size + py, n_cells).to(device)  # [C, P] int64

        # frontier rectangles as half-open [x0, x1) x [y0, y1), clipped to [0, L]; the 4 rects
        # use 12 distinct summed-area-table points
        r = cfg.sense_radius

        def clip(t):
            return t.clamp(0, size)

        px_ = {"lo": clip(xs - r), "mid": xs, "next": clip(xs + 1), "hi": clip(xs + r + 1)}
        py_ = {"lo": clip(ys - r), "mid": ys, "next": clip(ys + 1), "hi": clip(ys + r + 1)}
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
        s = size + 1
        corners = torch.stack([px_[a] * s + py_[b] for a, b in points], 1)  # [C, 12]
        self.frontier_corners = corners.to(device)
        area = torch.stack([(px_[x1] - px_[x0]) * (py_[y1] - py_[y0]) for x0, x1, y0, y1 in rects],
                           1).to(torch.float64)
        inv = torch.where(area > 0, 1.0 / area.clamp_min(1.0), 0.0)
        self.frontier_inv_area = inv.to(torch.float32).to(device)  # [C, 4]
        self.frontier_sign = sign.to(device)  # [12, 4]
        self.sat_stride = s * s

        # pairwise relative positions: rel = (x_j - x_i + L-1) * (2L-1) + (y_j - y_i + L-1),
        # plus rel_span when j is faulty
        span = 2 * size - 1
        self.rel_span = span * span
        self.rel_const = (size - 1) * span + (size - 1)
        self.u = (xs * span + ys).to(torch.int32).to(device)  # [C]
        rx = torch.arange(span).repeat_interleave(span) - (size - 1)
        ry = torch.arange(span).repeat(span) - (size - 1)
        d2 = rx * rx + ry * ry
        direction = (rx.sign() + 1) * 3 + (ry.sign() + 1)
        inside = d2 <= cfg.comm_d2
        healthy_code = torch.where(inside, direction, NOT_NEIGHBOUR)
        faulty_code = torch.where(inside, direction + 9, NOT_NEIGHBOUR)
        self.pair_code = torch.cat([healthy_code, faulty_code]).to(torch.uint8).to(device)
        self.pair_d2 = d2.to(device)


class ObservationBuilder:
    """Builds the observations of ``n_worlds`` worlds with preallocated scratch buffers.

    Only the returned observation is a fresh tensor; everything else is reused between calls.
    """

    def __init__(self, tables: ObservationTables, n_worlds: int, device: torch.device):
        self.t = t = tables
        self.W, self.N = n_worlds, t.n_uavs
        m, n = self.W * self.N, self.N
        lay = t.layout
        self.width1 = lay["y_bits"][1]  # energy, status, x bits, y bits
        self.p = lay["patch"][1] - lay["patch"][0]
        f32, i64 = torch.float32, torch.int64

        def buf(*shape, dtype=f32):
            return torch.empty(shape, dtype=dtype, device=device)

        self.piece1 = buf(m, self.width1)
        self.pidx = buf(m, self.p, dtype=i64)
        self.patch8 = buf(m * self.p, dtype=torch.int8)
        self.patch = buf(m, self.p)
        self.rel = buf(self.W, n, n, dtype=torch.int32)
        self.code8 = buf(m * n, dtype=torch.uint8)
        self.code = buf(m, n, dtype=i64)
        # neighbour counts (18) | frontier (4) | dump column for non-neighbours
        self.piece3 = buf(m, N_BUCKETS + 4 + 1)
        self.ones = torch.full((m, n), 1.0 / n, dtype=f32, device=device)
        self.corners = buf(m, 12, dtype=i64)
        self.sat_vals = buf(m * 12)
        self.front = buf(m, 4)
        self.inv_area = buf(m, 4)

    def pair_codes(self, u: torch.Tensor, status: torch.Tensor) -> torch.Tensor:
        """Neighbour codes ``[W*N*N]`` uint8 (0..17 neighbour buckets, 22 otherwise, self 22)
        for UAVs with relative-position keys ``u`` (int32 ``[W, N]``) and ``status`` ``[W*N]``."""
        t, W, N = self.t, self.W, self.N
        uj = (~status).view(W, N).to(torch.int32).mul_(t.rel_span).add_(t.rel_const).add_(u)
        torch.sub(uj.unsqueeze(1), u.unsqueeze(2), out=self.rel)
        code = torch.index_select(t.pair_code, 0, self.rel.view(-1), out=self.code8)
        code.view(W, N, N).diagonal(dim1=1, dim2=2).fill_(NOT_NEIGHBOUR)
        return code

    def build(self, cell, energy, status, code8, cell_map, map_off, sat, sat_off):
        """The observation ``[W*N, D]`` float32 (a fresh tensor).

        ``cell`` / ``energy`` / ``status``: flat ``[W*N]``; ``code8``: :meth:`pair_codes`;
        ``cell_map``: the flat int8 maps; ``map_off`` / ``sat_off``: ``[W*N, 1]`` offsets of each
        UAV's world into the map and the flat summed-area tables.
        """
        t, m = self.t, cell.shape[0]
        p1 = self.piece1
        torch.mul(energy, t.energy_scale, out=p1[:, 0])
        p1[:, 1].copy_(status)
        torch.index_select(t.pos_bits, 0, cell, out=p1[:, 2:])
        pidx = torch.index_select(t.patch_idx, 0, cell, out=self.pidx).add_(map_off)
        torch.index_select(cell_map, 0, pidx.view(-1), out=self.patch8)
        self.patch.copy_(self.patch8.view(m, self.p))
        p3 = self.piece3.zero_()
        self.code.copy_(code8.view(m, self.N))
        p3.scatter_add_(1, self.code, self.ones)
        corners = torch.index_select(t.frontier_corners, 0, cell, out=self.corners).add_(sat_off)
        vals = torch.index_select(sat.view(-1), 0, corners.view(-1), out=self.sat_vals)
        torch.mm(vals.view(m, 12), t.frontier_sign, out=self.front)
        inv = torch.index_select(t.frontier_inv_area, 0, cell, out=self.inv_area)
        torch.mul(self.front, inv, out=p3[:, N_BUCKETS: N_BUCKETS + 4])
        return torch.cat([p1, self.patch, p3[:, : N_BUCKETS + 4]], 1)

"""The vectorised multi-UAV ground-exploration environment (TorchRL ``EnvBase``).

The rules, the step order, the emitted keys and the observation layout are the contract of
``docs/environment.md`` (checked by ``tests/test_env_rules.py``, ``tests/test_env_properties.py``
and ``tests/test_env_torchrl.py``).
"""

from __future__ import annotations

import numpy as np
import torch
from tensordict import TensorDict, TensorDictBase
from torchrl.data import Bounded, Categorical, Composite, Unbounded
from torchrl.envs import EnvBase

from .config import EnvConfig, observation_dim, validate_config
from .observation import (
    RESCUER,
    ObservationBuilder,
    ObservationTables,
    cell_coords,
    observation_layout,
    sat_from_explored,
    square_offsets,
)

__all__ = ["UAVExplorationEnv"]

# action -> (dx, dy): 0 forward (y+1), 1 backward (y-1), 2 left (x-1), 3 right (x+1), 4 hover
MOVES = ((0, 1), (0, -1), (-1, 0), (1, 0), (0, 0))
N_ACTIONS = 5


class _State:
    """The state of all worlds (flattened batch ``W``): cells ``[W, N]`` (``x * L + y``), energies
    ``[W, N]``, the explored maps ``[W, L*L+1]`` int8 (last: off-map marker -1), the summed-area
    tables of the unexplored cells ``[W, L+1, L+1]`` (``None`` without the frontier features),
    counters and flags ``[W, 1]``.

    With a fault process on (``None`` otherwise): ``status`` ``[W, N]`` bool (healthy; its own
    state, no longer ``energy > 0``), ``rates`` ``[3, W, 1]`` float32 (this episode's
    ``fault_rate``, ``loss_prob``, ``link_drop`` per world); with ``loss_prob``: ``lost``
    ``[W, N]`` bool and the counter ``n_lost``; with ``fault_rate``: the counter
    ``breakdowns``; with ``link_drop``: ``link_up`` ``[W, N, N]`` bool (the last link draw)."""

    __slots__ = ("cell", "energy", "map", "work", "sat", "coverage", "repaired", "faults", "t",
                 "terminated", "truncated", "status", "rates", "lost", "n_lost", "breakdowns",
                 "link_up")


class UAVExplorationEnv(EnvBase):
    """L x L grid, N UAVs with batteries, faults and rescues; ``batch_size`` worlds at once.

    Args:
        size, uavs, max_steps, comm_range, explore_radius, energy_init, energy_cost,
        rescue_range, rescue_energy, new_cell_reward, barrier_penalty, global_scale: the
            the rule parameters of ``docs/environment.md``, with its defaults.
        view_radius: radius of the explored-map patch in the observation (``(2v+1)^2`` values).
        sense_radius: reach of the four frontier rectangles in the observation.
        frontier_sensors: whether the observation has the four frontier features (False: they
            are left out, and no summed-area table is kept).
        near_offsets: neighbour counts per status at the 9 exact offsets within one cell plus 8
            far directions (17, True), or by direction only, same cell included (9, False: the
            paper's description).
        beacon_radius: reach (Euclidean) of the two beacons in the observation, the offsets to
            the nearest healthy and the nearest faulty other UAV (0: no beacons).
        unexplored_beacon_radius: reach (Euclidean) of the unexplored beacon in the observation,
            the offset to the nearest unexplored cell of the shared explored map (0: off).
        position_bits: bits of the binary x and y codes (``None``: ``ceil(log2 size)``). A larger
            value lets one policy run on larger maps (6 bits: up to 64 x 64).
        fault_rate, loss_prob, link_drop: the three fault processes (random breakdowns, lost
            UAVs, broken links), each a probability or a range ``[low, high]`` drawn per world
            at each reset; 0 (the default) is off and leaves the env exactly as without them.
        batch_size: the worlds stepped together: ``()``, an int, or a sequence of ints.
        device: where every tensor lives (CPU or CUDA, unchanged code); :meth:`to` moves it.
        seed: seeds the private generator (``None``: drawn from torch's global generator). It
            is a CPU generator on every device (the reset draws are moved to ``device``), so a
            seed gives the same episodes on CPU and CUDA.
        render_mode: ``None`` or ``"rgb_array"``; :meth:`render` works in both.

    Emitted keys (``*B`` = ``batch_size``, ``N`` = ``uavs``, ``L`` = ``size``):
    ``("agents", "observation")`` float32 ``[*B, N, obs_dim]``, ``("agents", "adjacency")`` bool
    ``[*B, N, N]`` (no self loops), ``("agents", "status")`` bool ``[*B, N]``,
    ``("agents", "energy")`` int64 ``[*B, N]``, ``("agents", "position")`` int64 ``[*B, N, 2]``,
    ``("agents", "reward")`` float32 ``[*B, N, 1]`` (step only), ``"done"``, ``"terminated"``,
    ``"truncated"`` bool ``[*B, 1]``, ``"explored"`` bool ``[*B, L, L]`` indexed ``[x, y]``,
    ``"coverage"``, ``"repaired"``, ``"faults"`` int64 ``[*B, 1]``. Input: ``("agents",
    "action")`` int64 ``[*B, N]`` in ``0..4`` (a one-hot ``[*B, N, 5]`` is accepted too).
    Only with their fault process on: ``("agents", "breakdown_draw")``, ``"breakdowns"``,
    ``"fault_rate"`` (``fault_rate``); ``("agents", "lost")``, ``("agents", "loss_draw")``,
    ``"lost"``, ``"loss_prob"`` (``loss_prob``); ``("agents", "link_up")`` ``[*B, N, N]``,
    ``"link_drop"`` (``link_drop``): see ``docs/environment.md``, Keys.

    Observation layout (float32, per UAV; 59 values at the defaults): energy / max(energy_init[1],
    rescue_energy) (1); status 0/1 (1); x in binary, MSB first (ceil(log2 L), 5); y likewise (5);
    explored patch of radius ``view_radius`` (1 explored, 0 unexplored, -1 off-map; 9); healthy
    other UAVs within comm_range, / N: at their exact offset when at most one cell away in x and
    y (9), else by direction (sign dx, sign dy) (8) (``near_offsets=False``: 9 by direction,
    same cell included); the same for faulty ones (17, or 9); fraction of unexplored cells in the
    north/south/west/east rectangles of reach ``sense_radius`` (4, absent with
    ``frontier_sensors=False``); the beacons (6, with ``beacon_radius > 0``); the unexplored
    beacon (3, with ``unexplored_beacon_radius > 0``). See
    :mod:`ergn_rl.envs.observation` and :attr:`observation_layout`.

    Reset: ``reset(td, set_state=True)`` starts from ``("agents", "position")`` and/or
    ``("agents", "energy")`` in ``td`` (declared in ``state_spec``); TorchRL's ``"_reset"`` mask
    ``[*B, 1]`` resets only some worlds (pass the current tensordict and ``set_state=False``, as
    collectors do). At reset every UAV, faulty ones included, explores around its cell.
    """

    batch_locked = True
    # reset(td, set_state=True) starts from the td's ("agents", "position") / ("agents", "energy")
    _supports_set_state = True

    def __init__(
        self,
        size: int = 30,
        uavs: int = 10,
        max_steps: int = 200,
        comm_range: float = 4.0,
        explore_radius: int = 0,
        energy_init=(20, 40),
        energy_cost: int = 1,
        rescue_range: float = 1.0,
        rescue_energy: int = 20,
        new_cell_reward: float = 10.0,
        barrier_penalty: float = 10.0,
        global_scale: float = 100.0,
        view_radius: int = 1,
        sense_radius: int = 5,
        position_bits: int | None = None,
        beacon_radius: int = 0,
        frontier_sensors: bool = True,
        near_offsets: bool = True,
        unexplored_beacon_radius: int = 0,
        fault_rate=0.0,
        loss_prob=0.0,
        link_drop=0.0,
        batch_size=(),
        device="cpu",
        seed: int | None = None,
        render_mode: str | None = None,
    ):
        cfg = validate_config(
            size=size, uavs=uavs, max_steps=max_steps, comm_range=comm_range,
            explore_radius=explore_radius, energy_init=energy_init, energy_cost=energy_cost,
            rescue_range=rescue_range, rescue_energy=rescue_energy,
            new_cell_reward=new_cell_reward, barrier_penalty=barrier_penalty,
            global_scale=global_scale, view_radius=view_radius, sense_radius=sense_radius,
            position_bits=position_bits, batch_size=batch_size, beacon_radius=beacon_radius,
            frontier_sensors=frontier_sensors, near_offsets=near_offsets,
            unexplored_beacon_radius=unexplored_beacon_radius,
            fault_rate=fault_rate, loss_prob=loss_prob, link_drop=link_drop,
        )
        if render_mode not in (None, "rgb_array"):
            raise ValueError(f"render_mode must be None or 'rgb_array', got {render_mode!r}")
        if seed is not None and (isinstance(seed, bool) or not isinstance(seed, (int, np.integer))):
            raise ValueError(f"seed must be an int or None, got {seed!r}")
        super().__init__(device=torch.device(device), batch_size=cfg.batch_size)
        self.config: EnvConfig = cfg
        self.render_mode = render_mode
        self.n_agents = cfg.uavs
        self.obs_dim = cfg.obs_dim
        self._W = cfg.n_worlds
        self._agent_batch = torch.Size((*cfg.batch_size, cfg.uavs))
        self._build_constants()
        self._make_specs()
        self._gen = torch.Generator()  # on CPU whatever the device: see ``seed``
        self.set_seed(seed)
        self._init_state()

    # ------------------------------------------------------------------ public helpers
    @staticmethod
    def observation_dim(*args, **fields) -> int:
        """``obs_dim`` for a configuration, without building an environment (the scenario
        fields; those the observation does not depend on are ignored)."""
        return observation_dim(*args, **fields)

    @property
    def observation_layout(self) -> list[tuple[str, int, int]]:
        """``[(name, start, stop), ...]``: where each feature sits in the observation."""
        return observation_layout(self.config)

    @property
    def size(self) -> int:
        return self.config.size

    def to(self, device) -> UAVExplorationEnv:
        """Move the specs, the lookup tables and every world's state to ``device`` (the
        generator stays on the CPU); returns ``self``."""
        before = self.device
        super().to(device)
        if self.device != before:
            state = self.world_state()
            self._build_constants()
            self.load_world_state(state)
        return self

    # ------------------------------------------------------------------ set-up
    def _build_constants(self) -> None:
        cfg, dev, W = self.config, self.device, self._W
        L, N = cfg.size, cfg.uavs
        C = L * L
        self._L, self._N, self._C = L, N, C
        t = self._tables = ObservationTables(cfg, dev)
        xs, ys = cell_coords(L)
        # moving: next cell and barrier hit per (cell, action), index cell * 5 + action
        mv = torch.tensor(MOVES)
        nx, ny = xs[:, None] + mv[:, 0], ys[:, None] + mv[:, 1]
        inb = (nx >= 0) & (nx < L) & (ny >= 0) & (ny < L)
        nxt = torch.where(inb, nx * L + ny, torch.arange(C)[:, None])
        self._next_cell = nxt.reshape(-1).to(dev)
        self._hit = (~inb).reshape(-1).to(torch.float32).to(dev)
        self._pos_tbl = torch.stack([xs, ys], 1).to(dev)  # [C, 2] int64
        # exploring: the square of radius explore_radius; off-map cells -> the marker (index C)
        dx, dy = square_offsets(cfg.explore_radius)
        self._K = K = dx.numel()
        tx, ty = xs[:, None] + dx, ys[:, None] + dy
        on = (tx >= 0) & (tx < L) & (ty >= 0) & (ty < L)
        self._explore_idx = torch.where(on, tx * L + ty, C).to(dev)  # [C, K]
        # summed-area-table update rows, [step_x | step_y] per entry: step_x[c] = (x_c < X),
        # step_y[c] = (y_c < Y) for X, Y = 0..L. Row C is the off-map marker (zeros); rows C+1..
        # are for entries that discovered nothing (step_x zero)
        ar = torch.arange(L + 1)
        step_x = torch.cat([(xs[:, None] < ar), torch.zeros(1, L + 1, dtype=torch.bool)])
        step_y = torch.cat([(ys[:, None] < ar), torch.zeros(1, L + 1, dtype=torch.bool)])
        rows = torch.cat([torch.cat([step_x, step_y], 1),
                          torch.cat([torch.zeros_like(step_x), step_y], 1)])
        self._sat_rows = rows.to(torch.float32).to(dev)  # [2(C+1), 2(L+1)]
        self._recip = torch.cat([torch.zeros(1), 1.0 / torch.arange(1, N * K + 1)]).to(dev)
        # explore bookkeeping runs on the int8 map itself (counts of explorers, then an election
        # among them) when ids fit in int8, else on an int32 mirror of it
        self._small_ids = N * K <= 125
        work_dtype = torch.int8 if self._small_ids else torch.int32
        self._entry_ids = (torch.arange(N * K, device=dev) + 2).to(work_dtype).expand(W, N * K)
        self._builder = ObservationBuilder(t, W, dev)
        if cfg.link_drops_on:  # entry [i, j] of [N, N] -> its pair i < j (row-major), the
            iu = torch.triu_indices(N, N, 1)  # diagonal -> one more (False) column
            self._n_pairs = P = iu.shape[1]
            pair_of = torch.full((N * N,), P, dtype=torch.int64)
            pair_of[iu[0] * N + iu[1]] = pair_of[iu[1] * N + iu[0]] = torch.arange(P)
            self._pair_of = pair_of.to(dev)
        if t.frontier:
            self._sat_ac = torch.empty(W * N * K, 2 * (L + 1), device=dev)

    def _make_specs(self) -> None:
        cfg, dev = self.config, self.device
        B, N, L, D = tuple(cfg.batch_size), cfg.uavs, cfg.size, cfg.obs_dim
        agent_shape = (*B, N)
        self.observation_spec = Composite(
            agents=Composite(
                observation=Unbounded((*B, N, D), dtype=torch.float32, device=dev),
                adjacency=Categorical(2, (*B, N, N), dtype=torch.bool, device=dev),
                status=Categorical(2, agent_shape, dtype=torch.bool, device=dev),
                energy=Unbounded(agent_shape, dtype=torch.int64, device=dev),
                position=Bounded(0, L - 1, (*B, N, 2), dtype=torch.int64, device=dev),
                shape=agent_shape, device=dev,
            ),
            explored=Categorical(2, (*B, L, L), dtype=torch.bool, device=dev),
            coverage=Bounded(0, L * L, (*B, 1), dtype=torch.int64, device=dev),
            repaired=Unbounded((*B, 1), dtype=torch.int64, device=dev),
            faults=Unbounded((*B, 1), dtype=torch.int64, device=dev),
            shape=B, device=dev,
        )
        self._add_fault_specs(self.observation_spec)
        self.action_spec = Composite(
            agents=Composite(
                action=Categorical(N_ACTIONS, agent_shape, dtype=torch.int64, device=dev),
                shape=agent_shape, device=dev,
            ),
            shape=B, device=dev,
        )
        self.reward_spec = Composite(
            agents=Composite(
                reward=Unbounded((*B, N, 1), dtype=torch.float32, device=dev),
                shape=agent_shape, device=dev,
            ),
            shape=B, device=dev,
        )
        # the state a reset may start from (reset(td, set_state=True)); declaring it lets
        # TorchRL (and wrappers such as TransformedEnv) forward it to the reset
        self.state_spec = Composite(
            agents=Composite(
                position=Bounded(0, L - 1, (*B, N, 2), dtype=torch.int64, device=dev),
                energy=Unbounded(agent_shape, dtype=torch.int64, device=dev),
                shape=agent_shape, device=dev,
            ),
            shape=B, device=dev,
        )
        self.done_spec = Composite(
            done=Categorical(2, (*B, 1), dtype=torch.bool, device=dev),
            terminated=Categorical(2, (*B, 1), dtype=torch.bool, device=dev),
            truncated=Categorical(2, (*B, 1), dtype=torch.bool, device=dev),
            shape=B, device=dev,
        )

    def _add_fault_specs(self, spec: Composite) -> None:
        """The keys of the fault processes that are on (``docs/environment.md``, Keys)."""
        cfg, dev = self.config, self.device
        B, N = tuple(cfg.batch_size), cfg.uavs
        agents = spec["agents"]

        def flag(*shape):
            return Categorical(2, shape, dtype=torch.bool, device=dev)

        def world(dtype):
            return Unbounded((*B, 1), dtype=dtype, device=dev)

        if cfg.breakdowns_on:
            agents["breakdown_draw"] = flag(*B, N)
            spec["breakdowns"], spec["fault_rate"] = world(torch.int64), world(torch.float32)
        if cfg.losses_on:
            agents["lost"], agents["loss_draw"] = flag(*B, N), flag(*B, N)
            spec["lost"], spec["loss_prob"] = world(torch.int64), world(torch.float32)
        if cfg.link_drops_on:
            agents["link_up"] = flag(*B, N, N)
            spec["link_drop"] = world(torch.float32)

    def _init_state(self) -> None:
        W, N, C, L, dev = self._W, self._N, self._C, self._L, self.device
        self._s = _State()  # plain attributes: nn.Module.__setattr__ is slow in the step
        # explored maps: per world C cells (0/1) + one off-map marker (-1), flat int8
        self._s.map = torch.zeros(W, C + 1, dtype=torch.int8, device=dev)
        self._s.map[:, C] = -1
        self._s.work = self._s.map if self._small_ids else self._s.map.to(torch.int32)
        self._s.cell = torch.zeros(W, N, dtype=torch.int64, device=dev)
        self._s.energy = torch.zeros(W, N, dtype=torch.int64, device=dev)
        self._s.sat = (torch.zeros(W, L + 1, L + 1, dtype=torch.float32, device=dev)
                       if self._tables.frontier else None)
        zero = torch.zeros(W, 1, dtype=torch.int64, device=dev)
        self._s.coverage, self._s.repaired, self._s.faults, self._s.t = zero, zero, zero, zero
        self._init_fault_state()
        false = torch.zeros(W, 1, dtype=torch.bool, device=dev)
        self._s.terminated, self._s.truncated = false, false
        # a placeholder state (no random draw, so that the seed's first episode is the first reset)
        cell = torch.arange(N, device=dev).expand(W, N)
        energy = torch.full((W, N), self.config.energy_high, dtype=torch.int64, device=dev)
        self._reset_worlds(None, cell, energy, draw_faults=False)

    def _init_fault_state(self) -> None:
        """The state slots of the fault processes that are on (see :class:`_State`); ``None``
        for the others, so that an env without faults keeps today's state."""
        cfg, W, N, dev = self.config, self._W, self._N, self.device
        s = self._s
        s.status = s.rates = s.lost = s.n_lost = s.breakdowns = s.link_up = None
        if not cfg.faults_on:
            return
        zero = torch.zeros(W, 1, dtype=torch.int64, device=dev)
        s.status = torch.zeros(W, N, dtype=torch.bool, device=dev)
        lows = torch.tensor([cfg.fault_rate[0], cfg.loss_prob[0], cfg.link_drop[0]])
        s.rates = lows.to(torch.float32).view(3, 1, 1).expand(3, W, 1).contiguous().to(dev)
        if cfg.breakdowns_on:
            s.breakdowns = zero
        if cfg.losses_on:
            s.lost = torch.zeros(W, N, dtype=torch.bool, device=dev)
            s.n_lost = zero
        if cfg.link_drops_on:
            s.link_up = ~torch.eye(N, dtype=torch.bool, device=dev).expand(W, N, N).contiguous()

    def _set_seed(self, seed: int | None) -> None:
        if seed is None:
            seed = int(torch.randint(0, 2**62, (), dtype=torch.int64).item())
        self._gen.manual_seed(int(seed))

    # ------------------------------------------------------------------ state views
    @property
    def explored(self) -> torch.Tensor:
        """The explored maps ``[W, L, L]`` bool (a view of the internal state: do not modify)."""
        W, C, L = self._W, self._C, self._L
        return self._s.map[:, :C].view(torch.bool).view(W, L, L)

    @property
    def positions(self) -> torch.Tensor:
        """``[W, N, 2]`` int64 positions of the current state (flattened batch)."""
        return self._pos_tbl.index_select(0, self._s.cell.view(-1)).view(self._W, self._N, 2)

    def world_state(self) -> dict:
        """Everything the next step and reset depend on: a copy of every world's state (the
        ``_State`` slots, on CPU) and of the generator. :meth:`load_world_state` of an env
        built with the same scenario and batch continues exactly where this one is."""
        state = {name: getattr(self._s, name).cpu().clone()
                 for name in _State.__slots__ if name != "work" and getattr(self._s, name)
                 is not None}
        state["generator"] = self._gen.get_state()
        return state

    def load_world_state(self, state: dict) -> None:
        """Restore a :meth:`world_state`; a state of another shape (or of other fault
        processes) is refused."""
        extra = [k for k in state if k in _State.__slots__ and getattr(self._s, k) is None]
        if extra:
            raise ValueError(f"world state has {extra}, which this env does not keep: it was "
                             "saved by an env with other fault processes or features")
        for name in _State.__slots__:
            if name == "work" or getattr(self._s, name) is None:
                continue
            if name not in state:
                raise ValueError(f"world state lacks {name!r}: it was saved by an env with "
                                 "other fault processes (fault_rate, loss_prob, link_drop)")
            now, saved = getattr(self._s, name), state[name]
            if saved.shape != now.shape or saved.dtype != now.dtype:
                raise ValueError(f"world state {name!r}: {tuple(saved.shape)} {saved.dtype} "
                                 f"does not fit this env's {tuple(now.shape)} {now.dtype}")
            setattr(self._s, name, saved.to(self.device).clone())
        self._s.work = self._s.map if self._small_ids else self._s.map.to(torch.int32)
        self._gen.set_state(state["generator"])

    # ------------------------------------------------------------------ reset
    def _check_given(self, value, name: str, shape: tuple) -> torch.Tensor:
        if not isinstance(value, torch.Tensor):
            value = torch.as_tensor(value)
        value = value.to(self.device)
        if tuple(value.shape) != shape:
            raise ValueError(f"reset: ('agents', '{name}') must have shape {shape}, "
                             f"got {tuple(value.shape)}")
        if value.dtype == torch.bool or value.is_complex():
            raise ValueError(f"reset: ('agents', '{name}') must be integer, got {value.dtype}")
        if value.is_floating_point():
            if not bool(torch.isfinite(value).all()) or bool((value != value.round()).any()):
                raise ValueError(f"reset: ('agents', '{name}') must hold integers, got "
                                 "non-integer values")
        return value.to(torch.int64)

    def _reset(self, tensordict: TensorDictBase | None = None, set_state: bool | None = None,
               **kwargs) -> TensorDictBase:
        B, N, W, L = tuple(self.batch_size), self._N, self._W, self._L
        mask = cell = energy = None
        if tensordict is not None and set_state is not False:
            p = tensordict.get(("agents", "position"), None)
            if p is not None:
                pos = self._check_given(p, "position", (*B, N, 2)).reshape(W, N, 2)
                if bool(((pos < 0) | (pos >= L)).any()):
                    raise ValueError(f"reset: ('agents', 'position') must lie on the map, "
                                     f"0 <= x, y < {L}")
                cell = pos[..., 0] * L + pos[..., 1]
            e = tensordict.get(("agents", "energy"), None)
            if e is not None:
                energy = self._check_given(e, "energy", (*B, N)).reshape(W, N)
                if bool((energy < 0).any()):
                    raise ValueError("reset: ('agents', 'energy') must be >= 0")
        if tensordict is not None:
            r = tensordict.get("_reset", None)
            if r is not None:
                mask = r.to(self.device).reshape(W, -1).any(-1)
        self._reset_worlds(mask, cell, energy)
        return self._pack(self._observe_state(), reward=None)

    def _reset_worlds(self, mask, cell, energy, draw_faults: bool = True) -> None:
        """Reset the worlds where ``mask`` ([W] bool, None = all) is True, from the given
        ``cell`` / ``energy`` ([W, N]) where not None, sampled otherwise (then, with the fault
        processes on, the ranged rates and the links; not with ``draw_faults=False``)."""
        cfg, W, N, C, dev = self.config, self._W, self._N, self._C, self.device
        if mask is None:
            sel = torch.arange(W, device=dev)
            mask = torch.ones(W, dtype=torch.bool, device=dev)
        else:
            mask = mask.to(torch.bool)
            sel = mask.nonzero().squeeze(1)
        n = int(sel.numel())
        if n == 0:
            return
        if cell is None:  # drawn on the CPU generator, whatever the device (see ``seed``)
            keys = torch.rand(n, C, generator=self._gen)
            cell = keys.topk(N, dim=1).indices.to(dev)
        else:
            cell = cell.index_select(0, sel)
        if energy is None:
            energy = torch.randint(cfg.energy_low, cfg.energy_high + 1, (n, N),
                                   generator=self._gen, dtype=torch.int64).to(dev)
        else:
            energy = energy.index_select(0, sel)
        self._s.cell = self._s.cell.index_copy(0, sel, cell)
        self._s.energy = self._s.energy.index_copy(0, sel, energy)
        # explored map: clear the reset worlds, then every UAV explores around itself
        mp = self._s.map
        mp[:, :C].masked_fill_(mask.view(W, 1), 0)
        idx = self._explore_index(self._s.cell.view(-1))
        val = torch.gather(mp, 1, idx)
        src = torch.where(mask.view(W, 1) & (val == 0), torch.ones_like(val), val)
        mp.scatter_(1, idx, src)
        if self._s.work is not self._s.map:
            self._s.work.copy_(self._s.map)
        cov = mp[:, :C].sum(1, keepdim=True, dtype=torch.int64)
        m1 = mask.view(W, 1)
        self._s.coverage = torch.where(m1, cov, self._s.coverage)
        if self._s.sat is not None:
            sat = sat_from_explored(self.explored.index_select(0, sel))
            self._s.sat = self._s.sat.index_copy(0, sel, sat)
        zero = torch.zeros((), dtype=torch.int64, device=dev)
        self._s.repaired = torch.where(m1, zero, self._s.repaired)
        self._s.faults = torch.where(m1, zero, self._s.faults)
        self._s.t = torch.where(m1, zero, self._s.t)
        self._s.terminated = self._s.terminated & ~m1
        self._s.truncated = self._s.truncated & ~m1
        if self._s.status is not None:
            self._reset_fault_state(sel, m1, energy, draw_faults)

    def _reset_fault_state(self, sel, m1, energy, draw: bool) -> None:
        """The fault state of the reset worlds ``sel`` (``[n]``; ``m1`` ``[W, 1]`` bool): status
        ``energy > 0`` (``energy`` ``[n, N]``), nobody lost, counters 0; each ranged rate drawn
        uniformly from its range (in the order fault_rate, loss_prob, link_drop), then the
        links (``link_drop`` on). Nothing is drawn when ``draw`` is False."""
        cfg, s, n = self.config, self._s, int(sel.numel())
        s.status = s.status.index_copy(0, sel, energy > 0)
        zero = torch.zeros((), dtype=torch.int64, device=self.device)
        if s.breakdowns is not None:
            s.breakdowns = torch.where(m1, zero, s.breakdowns)
        if s.lost is not None:
            s.lost = s.lost & ~m1
            s.n_lost = torch.where(m1, zero, s.n_lost)
        if not draw:
            return
        for k, (low, high) in enumerate((cfg.fault_rate, cfg.loss_prob, cfg.link_drop)):
            if low < high:
                u = torch.rand(n, 1, generator=self._gen, dtype=torch.float64)
                rate = (low + (high - low) * u).to(torch.float32).to(self.device)
                s.rates = s.rates.clone()  # emitted rates are never changed in place
                s.rates[k].index_copy_(0, sel, rate)
        if s.link_up is not None:
            s.link_up = s.link_up.index_copy(0, sel, self._draw_links(s.rates[2].index_select(
                0, sel)))

    def _draw_links(self, drop: torch.Tensor) -> torch.Tensor:
        """One link draw for ``drop.shape[0]`` worlds (``drop`` ``[n, 1]``: their ``link_drop``):
        ``[n, N, N]`` bool, symmetric, diagonal False; the pair ``i < j`` (row-major order) is up
        unless its uniform draw is below ``drop``."""
        n, N, dev = drop.shape[0], self._N, self.device
        u = torch.rand(n, self._n_pairs, generator=self._gen).to(dev)
        up = torch.cat([u >= drop, torch.zeros(n, 1, dtype=torch.bool, device=dev)], 1)
        full = torch.gather(up.view(torch.uint8), 1, self._pair_of.expand(n, N * N))
        return full.view(torch.bool).view(n, N, N)

    def _draw_faults(self) -> tuple[torch.Tensor | None, torch.Tensor | None]:
        """This step's breakdown and loss draws, ``[W*N]`` bool each (``None``: process off):
        True where the UAV's uniform draw is below its world's ``fault_rate`` (resp.
        ``loss_prob``). Breakdowns are drawn first."""
        W, N, s = self._W, self._N, self._s
        out = []
        for k, on in ((0, self.config.breakdowns_on), (1, self.config.losses_on)):
            if on:
                u = torch.rand(W, N, generator=self._gen).to(self.device)
                out.append((u < s.rates[k]).view(-1))
            else:
                out.append(None)
        return out[0], out[1]

    # ------------------------------------------------------------------ step
    def _explore_index(self, cell: torch.Tensor) -> torch.Tensor:
        """Map indices ``[W, N*K]`` of the cells the UAVs on ``cell`` ([W*N]) explore (the
        off-map marker L*L for cells off the map)."""
        if self._K == 1:
            return cell.view(self._W, self._N)
        return self._explore_idx.index_select(0, cell).view(self._W, -1)

    def _parse_action(self, tensordict: TensorDictBase) -> torch.Tensor:
        B, N, W = tuple(self.batch_size), self._N, self._W
        a = tensordict.get(("agents", "action"), None)
        if a is None:
            raise ValueError("step: missing ('agents', 'action')")
        if not isinstance(a, torch.Tensor):
            a = torch.as_tensor(a, device=self.device)
        if tuple(a.shape) == (*B, N, N_ACTIONS):  # one-hot
            if a.dtype == torch.bool:
                a = a.to(torch.int64)
            ok = ((a == 0) | (a == 1)).all() & (a.sum(-1) == 1).all()
            if not bool(ok):
                raise ValueError(f"step: a one-hot ('agents', 'action') of shape "
                                 f"{(*B, N, N_ACTIONS)} must have exactly one 1 per UAV")
            return a.argmax(-1).reshape(W * N)
        if tuple(a.shape) != (*B, N):
            raise ValueError(f"step: ('agents', 'action') must have shape {(*B, N)} (integers "
                             f"0..4) or {(*B, N, N_ACTIONS)} (one-hot), got {tuple(a.shape)}")
        if a.dtype == torch.bool or a.is_complex():
            raise ValueError(f"step: ('agents', 'action') must be integer (0..4), got {a.dtype}")
        if a.is_floating_point():
            if not bool(torch.isfinite(a).all()) or bool((a != a.round()).any()):
                raise ValueError("step: ('agents', 'action') must hold integers 0..4, got "
                                 "non-integer values")
        lo, hi = torch.aminmax(a)
        lo_hi = torch.stack([lo, hi]).tolist()
        if lo_hi[0] < 0 or lo_hi[1] >= N_ACTIONS:
            raise ValueError(f"step: ('agents', 'action') must be in 0..{N_ACTIONS - 1}, got "
                             f"values in [{lo_hi[0]}, {lo_hi[1]}]")
        if a.dtype != torch.int64:
            a = a.to(torch.int64)
        return a.reshape(W * N)

    def _step(self, tensordict: TensorDictBase) -> TensorDictBase:
        out = self._raw_step(self._parse_action(tensordict))
        return self._pack(out, reward=out["reward"])

    def _raw_step(self, action: torch.Tensor) -> dict:
        """One step of every world, without TorchRL: ``action`` int64 ``[W*N]`` (or ``[W, N]``),
        already valid (0..4). Updates the state; returns a dict of flat tensors (``obs``
        ``[W*N, D]``, ``adj``, ``status``, ``energy``, ``position``, ``reward`` ``[W, N]``,
        ``explored``, ``coverage``, ``repaired``, ``faults``, ``terminated``, ``truncated``;
        with the fault processes on, ``extra``: ``{(group, name): tensor}`` of their keys).
        """
        cfg = self.config
        W, N, C, K = self._W, self._N, self._C, self._K
        cell0 = self._s.cell.view(-1)
        e0 = self._s.energy.view(-1)
        tracked = self._s.status is not None  # a fault process is on: status is its own state
        h0 = self._s.status.view(-1) if tracked else e0 > 0
        # 1. move (a faulty UAV hovers: action 4, never a hit)
        ca = torch.where(h0, action.view(-1), 4).add_(cell0, alpha=5)
        cell = self._next_cell.index_select(0, ca)
        hit = self._hit.index_select(0, ca)
        # 2. spend
        e1 = (e0 - h0 * cfg.energy_cost).clamp_min_(0) if cfg.energy_cost else e0
        h1 = h0 & (e1 > 0) if tracked else e1 > 0
        faulted = h0 & ~h1
        # 2b. breakdowns and losses (fault processes on)
        if tracked:
            h1, faulted, fx = self._fault_events(h1, faulted)
        # 3. explore. On the work map (0 unexplored, 1 explored, -1 off the map): add 1 per
        # healthy explorer on each unexplored cell (-> its number of explorers), then write each
        # explorer's id (>= 2) there and read back the one that stuck: that entry counts the cell
        idx = self._explore_index(cell)  # [W, N*K]
        wk = self._s.work
        val = torch.gather(wk, 1, idx)
        new = val == 0
        new &= h0.view(W, N) if K == 1 else h0.view(W, N, 1).expand(W, N, K).reshape(W, N * K)
        new_w = new.to(wk.dtype)
        wk.scatter_add_(1, idx, new_w)
        cnt = torch.gather(wk, 1, idx) * new_w
        ids = self._entry_ids
        wk.scatter_(1, idx, torch.where(new, ids, val))
        first = new & (torch.gather(wk, 1, idx) == ids)
        final = val + new_w  # 1 on the new cells, unchanged elsewhere
        wk.scatter_(1, idx, final)
        if wk is not self._s.map:
            self._s.map.scatter_(1, idx, final.to(torch.int8))
        share = self._recip.index_select(0, cnt.view(-1).to(torch.int64))  # recip[0] = 0
        if K > 1:
            share = share.view(W * N, K).sum(1)
        coverage = self._s.coverage + first.sum(1, keepdim=True)
        # the summed-area table of the unexplored map loses the new cells (no table without the
        # frontier features or with sense_radius 0)
        if self._tables.frontier:
            self._update_sat(idx, first)
        # 4. rescue: rescuers are the UAVs healthy after spending (pair code bit RESCUER); the
        # links of this step's observation are drawn first (the rescue does not read them)
        bld = self._builder
        lost = links = None
        if tracked:
            lost, links = fx.get("lost"), self._next_links()
        if cfg.rescue_energy > 0:
            code = bld.pair_codes(cell, h1, lost, links)
            rescued = (code.view(W * N, N).amax(1) >= RESCUER) & ~h1
            if not tracked:
                energy = torch.where(rescued, cfg.rescue_energy, e1)
            else:  # a lost UAV is never rescued; a broken one keeps more energy than that
                if self._s.lost is not None:
                    rescued &= ~fx["lost"]
                energy = torch.where(rescued, e1.clamp_min(cfg.rescue_energy), e1)
        else:
            code = bld.pair_codes(cell, None, lost, links)
            rescued = torch.zeros_like(h1)
            energy = e1
        status = h1 | rescued if tracked else energy > 0
        # 5. reward
        glob = (coverage - C).to(torch.float32).mul_(1.0 / cfg.global_scale)  # [W, 1]
        reward = share.mul_(cfg.new_cell_reward).add_(hit, alpha=-cfg.barrier_penalty)
        reward = reward.view(W, N).add_(glob)
        # 6. end, commit
        self._s.cell = cell.view(W, N)
        self._s.energy = energy.view(W, N)
        self._s.coverage = coverage
        self._s.faults = self._s.faults + faulted.view(W, N).sum(1, keepdim=True)
        self._s.repaired = self._s.repaired + rescued.view(W, N).sum(1, keepdim=True)
        self._s.t = self._s.t + 1
        self._s.truncated = self._s.t >= cfg.max_steps
        self._s.terminated = coverage >= C
        if tracked:
            self._commit_faults(status, fx)
        # 7. observe
        out = self._observe(cell, energy, status, bld.buckets(code, status),
                            fx if tracked else None)
        out["reward"] = reward
        return out

    def _fault_events(self, h1: torch.Tensor, faulted: torch.Tensor):
        """Step 4 with the fault processes on (flat ``[W*N]`` bool): ``h1`` healthy after the
        energy step, ``faulted`` the battery faults. Each UAV in ``h1`` whose breakdown draw is
        True breaks down; each fault event (either cause) whose loss draw is True is permanent.
        Returns the new ``h1``, every fault event, and ``fx``: the draws, the events and
        ``lost`` (``[W*N]``, including this step's), for :meth:`_commit_faults`."""
        brk, loss = self._draw_faults()
        fx = {"breakdown_draw": brk, "loss_draw": loss}
        if brk is not None:
            broke = h1 & brk
            h1 = h1 & ~brk
            faulted = faulted | broke
            fx["broke"] = broke
        if loss is not None:
            fx["newly_lost"] = faulted & loss
            fx["lost"] = self._s.lost.view(-1) | fx["newly_lost"]
        return h1, faulted, fx

    def _next_links(self) -> torch.Tensor | None:
        """Step 9's link draw (``link_drop`` on; stored at once, ``None`` otherwise)."""
        if self._s.link_up is None:
            return None
        self._s.link_up = self._draw_links(self._s.rates[2])
        return self._s.link_up

    def _commit_faults(self, status: torch.Tensor, fx: dict) -> None:
        """Store the status, the lost flags and the counters."""
        s, W, N = self._s, self._W, self._N
        s.status = status.view(W, N)
        if "broke" in fx:
            s.breakdowns = s.breakdowns + fx["broke"].view(W, N).sum(1, keepdim=True)
        if "lost" in fx:
            s.lost = fx["lost"].view(W, N)
            s.n_lost = s.n_lost + fx["newly_lost"].view(W, N).sum(1, keepdim=True)

    def _update_sat(self, idx: torch.Tensor, first: torch.Tensor) -> None:
        """Remove the newly explored cells (``first`` entries of ``idx``, ``[W, N*K]``) from the
        summed-area tables: ``S -= sum_m step_x(x_m) step_y(y_m)^T``, one batched matmul. On CPU,
        when few worlds found anything, only those worlds are updated (same result)."""
        W, C, L, M = self._W, self._C, self._L, idx.shape[1]
        sat = self._s.sat
        if self.device.type == "cpu":
            worlds = first.any(1).nonzero().squeeze(1)
            n = int(worlds.numel())
            if n == 0:
                return
            if 2 * n < W:
                sub_idx, sub_first = idx.index_select(0, worlds), first.index_select(0, worlds)
                rows = torch.add(sub_idx, ~sub_first, alpha=C + 1).view(-1)
                ac = self._sat_rows.index_select(0, rows).view(n, M, 2 * (L + 1))
                delta = torch.bmm(ac[:, :, : L + 1].transpose(1, 2), ac[:, :, L + 1:])
                sat.index_add_(0, worlds, delta, alpha=-1.0)
                return
        rows = torch.add(idx.view(-1), ~first.view(-1), alpha=C + 1)
        ac = torch.index_select(self._sat_rows, 0, rows, out=self._sat_ac).view(W, M, 2 * (L + 1))
        sat.baddbmm_(ac[:, :, : L + 1].transpose(1, 2), ac[:, :, L + 1:], alpha=-1.0)

    def _observe_state(self) -> dict:
        cell = self._s.cell.view(-1)
        energy = self._s.energy.view(-1)
        tracked = self._s.status is not None
        status = self._s.status.view(-1) if tracked else energy > 0
        fx = None
        if tracked:  # nothing is drawn at a reset but the links (in _reset_worlds)
            none = torch.zeros_like(status)
            fx = {"breakdown_draw": none, "loss_draw": none}
            if self._s.lost is not None:
                fx["lost"] = self._s.lost.view(-1)
            code = self._builder.pair_codes(cell, None, fx.get("lost"), self._s.link_up)
        else:
            code = self._builder.pair_codes(cell, None)
        return self._observe(cell, energy, status, self._builder.buckets(code, status), fx)

    def _observe(self, cell, energy, status, bucket, fx=None) -> dict:
        C = self._C
        adj = bucket < self._tables.n_buckets  # lost UAVs' pairs are no neighbours already
        if fx is not None and self._s.link_up is not None:
            adj &= self._s.link_up.view(-1)  # a sensed neighbour is no link
        obs = self._builder.build(cell, energy, status, bucket, self._s.map, self._s.sat)
        out = {
            "obs": obs,
            "adj": adj,
            "status": status,
            "energy": energy,
            "position": self._pos_tbl.index_select(0, cell),
            "explored": self._s.map[:, :C].view(torch.bool).clone(
                memory_format=torch.contiguous_format),
            "coverage": self._s.coverage,
            "repaired": self._s.repaired,
            "faults": self._s.faults,
            "terminated": self._s.terminated,
            "truncated": self._s.truncated,
        }
        if fx is not None:
            out["extra"] = self._fault_keys(fx)
        return out

    def _fault_keys(self, fx: dict) -> dict:
        """The emitted keys of the fault processes that are on: ``{(group, name): tensor}``,
        group ``"agents"`` (flat ``[W*N]`` or ``[W, N, N]``) or ``None`` (root, ``[W, 1]``)."""
        cfg, s = self.config, self._s
        out = {}
        if cfg.breakdowns_on:
            out["agents", "breakdown_draw"] = fx["breakdown_draw"]
            out[None, "breakdowns"], out[None, "fault_rate"] = s.breakdowns, s.rates[0]
        if cfg.losses_on:
            out["agents", "lost"], out["agents", "loss_draw"] = s.lost, fx["loss_draw"]
            out[None, "lost"], out[None, "loss_prob"] = s.n_lost, s.rates[1]
        if cfg.link_drops_on:
            out["agents", "link_up"], out[None, "link_drop"] = s.link_up, s.rates[2]
        return out

    # ------------------------------------------------------------------ output
    def _pack(self, out: dict, reward) -> TensorDictBase:
        B, N, L = self.batch_size, self._N, self._L
        agents = {
            "observation": out["obs"].view(*B, N, self.obs_dim),
            "adjacency": out["adj"].view(*B, N, N),
            "status": out["status"].view(*B, N),
            "energy": out["energy"].view(*B, N),
            "position": out["position"].view(*B, N, 2),
        }
        if reward is not None:
            agents["reward"] = reward.view(*B, N, 1)
        extra = out.get("extra", {})
        for (group, name), value in extra.items():
            if group is not None:
                agents[name] = value.view(*B, N, *value.shape[2:]) if value.dim() == 3 else \
                    value.view(*B, N)
        term, trunc = out["terminated"], out["truncated"]
        root = {
            "agents": TensorDict._new_unsafe(agents, batch_size=self._agent_batch,
                                             device=self.device),
            "done": (term | trunc).view(*B, 1),
            "terminated": term.view(*B, 1),
            "truncated": trunc.view(*B, 1),
            "explored": out["explored"].view(*B, L, L),
            "coverage": out["coverage"].view(*B, 1),
            "repaired": out["repaired"].view(*B, 1),
            "faults": out["faults"].view(*B, 1),
        }
        for (group, name), value in extra.items():
            if group is None:
                root[name] = value.view(*B, 1)
        return TensorDict._new_unsafe(root, batch_size=self.batch_size, device=self.device)

    # ------------------------------------------------------------------ rendering
    def render(self, world=0) -> np.ndarray:
        """RGB frame (``np.uint8 [H, W, 3]``) of one world in its current state."""
        from .render import render_frame

        W = self._W
        if isinstance(world, (tuple, list)):
            world = int(np.ravel_multi_index(tuple(world), tuple(self.batch_size)))
        world = int(world)
        if not 0 <= world < W:
            raise ValueError(f"render: world must be in [0, {W - 1}], got {world}")
        pos = self.positions[world]
        d = pos.unsqueeze(0) - pos.unsqueeze(1)
        adj = ((d * d).sum(-1) <= self.config.comm_d2) & ~torch.eye(self._N, dtype=torch.bool,
                                                                     device=self.device)
        s = self._s
        if s.link_up is not None:
            adj &= s.link_up[world]
        if s.lost is not None:
            adj &= ~(s.lost[world].unsqueeze(0) | s.lost[world].unsqueeze(1))
        return render_frame(
            explored=self.explored[world].cpu().numpy(),
            positions=pos.cpu().numpy(),
            energy=self._s.energy[world].cpu().numpy(),
            status=None if s.status is None else s.status[world].cpu().numpy(),
            adjacency=adj.cpu().numpy(),
            energy_scale=self.config.energy_norm,
            step=int(self._s.t[world, 0]),
            max_steps=self.config.max_steps,
            coverage=int(self._s.coverage[world, 0]),
            repaired=int(self._s.repaired[world, 0]),
            faults=int(self._s.faults[world, 0]),
        )

    def __repr__(self) -> str:
        c = self.config
        return (f"{type(self).__name__}(size={c.size}, uavs={c.uavs}, batch_size="
                f"{tuple(c.batch_size)}, obs_dim={self.obs_dim}, device={self.device})")


"""Validation of the environment configuration (``docs/environment.md`` lists the fields).

Every check raises :class:`ValueError` naming the field and what is allowed. Integers are never
silently truncated: ``1.5`` is an error, ``2.0`` is accepted as ``2``. Switches are real booleans
(``true | false``; ``0``, ``1`` and strings are refused). Hydra's ``ListConfig`` (and any other
sequence) is accepted for ``energy_init`` and for the ranges of the three fault probabilities
(``fault_rate``, ``loss_prob``, ``link_drop``: a number or ``[low, high]``). The observation's
layout and length follow from seven fields (:func:`observation_layout`, :func:`observation_dim`).
"""

from __future__ import annotations

import math
import numbers
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
import torch

__all__ = ["EnvConfig", "validate_config", "observation_dim", "observation_layout",
           "position_bits"]

#: neighbour buckets per status (healthy, faulty): 9 exact near offsets + 8 far directions, or
#: (``near_offsets = false``) the 8 directions and the same cell
BUCKETS_NEAR_FAR = 17
BUCKETS_DIRECTION = 9


def _as_int(name: str, value, *, low: int | None = None, high: int | None = None) -> int:
    """``value`` as a Python int, or a ValueError naming ``name`` and the allowed range."""
    rng = _range_text(low, high)
    if isinstance(value, bool) or value is None:
        raise ValueError(f"{name} must be an integer {rng}, got {value!r}")
    if isinstance(value, torch.Tensor):
        if value.numel() != 1:
            raise ValueError(f"{name} must be an integer {rng}, got a tensor of shape "
                             f"{tuple(value.shape)}")
        value = value.item()
    if isinstance(value, numbers.Integral):
        out = int(value)
    elif isinstance(value, numbers.Real):
        v = float(value)
        if not math.isfinite(v) or v != math.floor(v):
            raise ValueError(f"{name} must be an integer {rng}, got {value!r} (non-integer values "
                             "are not truncated)")
        out = int(v)
    else:
        raise ValueError(f"{name} must be an integer {rng}, got {value!r}")
    if (low is not None and out < low) or (high is not None and out > high):
        raise ValueError(f"{name} must be an integer {rng}, got {out}")
    return out


def _as_real(name: str, value, *, low: float = 0.0, strict: bool = False,
             allow_inf: bool = True) -> float:
    """``value`` as a float ``>= low`` (``> low`` when strict), or a ValueError."""
    rel = ">" if strict else ">="
    what = f"a real number {rel} {low:g}" + ("" if allow_inf else " (finite)")
    if isinstance(value, bool) or value is None:
        raise ValueError(f"{name} must be {what}, got {value!r}")
    if isinstance(value, torch.Tensor):
        if value.numel() != 1:
            raise ValueError(f"{name} must be {what}, got a tensor of shape {tuple(value.shape)}")
        value = value.item()
    if not isinstance(value, numbers.Real):
        raise ValueError(f"{name} must be {what}, got {value!r}")
    v = float(value)
    if math.isnan(v) or (not allow_inf and math.isinf(v)):
        raise ValueError(f"{name} must be {what}, got {value!r}")
    if v < low or (strict and v == low):
        raise ValueError(f"{name} must be {what}, got {value!r}")
    return v


def _as_bool(name: str, value) -> bool:
    """``value`` as a Python bool (a ``bool`` or a numpy bool), or a ValueError naming ``name``."""
    if isinstance(value, (bool, np.bool_)):
        return bool(value)
    raise ValueError(f"{name} must be a boolean (true | false), got {value!r}")


def _range_text(low, high) -> str:
    if low is not None and high is not None:
        return f"in [{low}, {high}]"
    if low is not None:
        return f">= {low}"
    if high is not None:
        return f"<= {high}"
    return ""


PROBABILITY = "a probability in [0, 1] or a range [low, high] with 0 <= low <= high <= 1"


def _as_probability(name: str, value) -> tuple[float, float]:
    """A fault probability: a number ``p`` -> ``(p, p)``, a range ``[low, high]`` -> itself,
    each in ``[0, 1]``; else a ValueError naming ``name``."""
    if isinstance(value, (str, bytes)) or value is None or isinstance(value, bool):
        raise ValueError(f"{name} must be {PROBABILITY}, got {value!r}")
    if isinstance(value, torch.Tensor):
        value = value.tolist()
    items = list(value) if hasattr(value, "__iter__") else [value, value]
    if len(items) != 2:
        raise ValueError(f"{name} must be {PROBABILITY}, got {len(items)} value(s): {items!r}")
    out = []
    for v in items:
        if isinstance(v, bool) or not isinstance(v, numbers.Real) or not 0.0 <= float(v) <= 1.0:
            raise ValueError(f"{name} must be {PROBABILITY}, got {value!r}")
        out.append(float(v))
    if out[0] > out[1]:
        raise ValueError(f"{name} must be {PROBABILITY}, got a reversed range {items!r}")
    return out[0], out[1]


def _sq_threshold(r: float, cap: int) -> int:
    """Largest integer ``d2`` with ``d2 <= r**2`` (``r**2`` in float64), capped at ``cap``.

    Squared distances between cells are integers, so ``d2 <= r**2`` is exactly ``d2 <= thr``.
    """
    if math.isinf(r):
        return cap
    return min(cap, math.floor(r * r))


def position_bits(size: int) -> int:
    """Number of bits of the binary x (or y) code: ``ceil(log2 size)``, at least 1."""
    return max(1, (int(size) - 1).bit_length())


def _as_position_bits(size: int, value) -> int:
    """``None`` -> ``ceil(log2 size)``; an explicit value must be at least that."""
    need = position_bits(size)
    if value is None:
        return need
    bits = _as_int("position_bits", value, low=1)
    if bits < need:
        raise ValueError(f"position_bits must be >= {need} (ceil(log2 size) for size={size}) "
                         f"or null, got {bits}")
    return bits


def _layout(bits: int, view_radius: int, beacon_radius: int, frontier_sensors: bool,
            near_offsets: bool, unexplored_beacon_radius: int = 0) -> list[tuple[str, int, int]]:
    per_status = BUCKETS_NEAR_FAR if near_offsets else BUCKETS_DIRECTION
    parts = [("energy", 1), ("status", 1), ("x_bits", bits), ("y_bits", bits),
             ("patch", (2 * view_radius + 1) ** 2), ("healthy_neighbours", per_status),
             ("faulty_neighbours", per_status)]
    if frontier_sensors:
        parts.append(("frontier", 4))
    if beacon_radius > 0:
        parts.append(("beacons", 6))
    if unexplored_beacon_radius > 0:
        parts.append(("unexplored", 3))
    out, start = [], 0
    for name, n in parts:
        out.append((name, start, start + n))
        start += n
    return out


def observation_layout(config: EnvConfig | None = None, /, *, size: int = 30,
                       view_radius: int = 1, position_bits: int | None = None,
                       beacon_radius: int = 0, frontier_sensors: bool = True,
                       near_offsets: bool = True, unexplored_beacon_radius: int = 0,
                       **_) -> list[tuple[str, int, int]]:
    """``[(name, start, stop), ...]``: where each feature sits in the observation.

    Of an :class:`EnvConfig` when one is given, else of the fields (validated; the other
    scenario fields are accepted and ignored, so ``observation_layout(**env_fields)`` works).
    """
    if config is not None:
        return _layout(config.bits, config.view_radius, config.beacon_radius,
                       config.frontier_sensors, config.near_offsets,
                       config.unexplored_beacon_radius)
    size = _as_int("size", size, low=1)
    return _layout(_as_position_bits(size, position_bits),
                   _as_int("view_radius", view_radius, low=0),
                   _as_int("beacon_radius", beacon_radius, low=0),
                   _as_bool("frontier_sensors", frontier_sensors),
                   _as_bool("near_offsets", near_offsets),
                   _as_int("unexplored_beacon_radius", unexplored_beacon_radius, low=0))


def observation_dim(size: int = 30, view_radius: int = 1, position_bits: int | None = None,
                    beacon_radius: int = 0, frontier_sensors: bool = True,
                    near_offsets: bool = True, unexplored_beacon_radius: int = 0, **_) -> int:
    """Length of one UAV's observation for this configuration:
    ``2 + 2 * bits + (2v+1)^2 + 2 * (17 if near_offsets else 9) + 4 * frontier_sensors
    + 6 * (beacon_radius > 0) + 3 * (unexplored_beacon_radius > 0)`` (59 at the defaults)."""
    return observation_layout(size=size, view_radius=view_radius, position_bits=position_bits,
                              beacon_radius=beacon_radius, frontier_sensors=frontier_sensors,
                              near_offsets=near_offsets,
                              unexplored_beacon_radius=unexplored_beacon_radius)[-1][2]


@dataclass(frozen=True)
class EnvConfig:
    """A validated configuration; ``comm_d2`` and ``rescue_d2`` are the exact integer thresholds
    on squared distances."""

    size: int
    uavs: int
    max_steps: int
    comm_range: float
    explore_radius: int
    energy_low: int
    energy_high: int
    energy_cost: int
    rescue_range: float
    rescue_energy: int
    new_cell_reward: float
    barrier_penalty: float
    global_scale: float
    view_radius: int
    sense_radius: int
    position_bits: int
    batch_size: torch.Size
    comm_d2: int
    rescue_d2: int
    beacon_radius: int = 0
    frontier_sensors: bool = True
    near_offsets: bool = True
    unexplored_beacon_radius: int = 0
    fault_rate: tuple[float, float] = (0.0, 0.0)
    loss_prob: tuple[float, float] = (0.0, 0.0)
    link_drop: tuple[float, float] = (0.0, 0.0)

    @property
    def breakdowns_on(self) -> bool:
        """``fault_rate`` is configured (its upper end is > 0): breakdowns are drawn."""
        return self.fault_rate[1] > 0

    @property
    def losses_on(self) -> bool:
        return self.loss_prob[1] > 0

    @property
    def link_drops_on(self) -> bool:
        return self.link_drop[1] > 0

    @property
    def faults_on(self) -> bool:
        """Any of the three fault processes is on (the env then keeps a status of its own)."""
        return self.breakdowns_on or self.losses_on or self.link_drops_on

    @property
    def n_cells(self) -> int:
        return self.size * self.size

    @property
    def n_worlds(self) -> int:
        return math.prod(self.batch_size)

    @property
    def energy_norm(self) -> int:
        """Energy is divided by this in the observation: ``max(energy_init[1], rescue_energy)``."""
        return max(self.energy_high, self.rescue_energy, 1)

    @property
    def obs_dim(self) -> int:
        return observation_layout(self)[-1][2]

    @property
    def bits(self) -> int:
        return self.position_bits


def _as_batch_size(value) -> torch.Size:
    if value is None:
        return torch.Size([])
    if isinstance(value, numbers.Integral) and not isinstance(value, bool):
        dims = [value]
    elif isinstance(value, torch.Size):
        dims = list(value)
    elif isinstance(value, Sequence) and not isinstance(value, (str, bytes)):
        dims = list(value)
    elif hasattr(value, "__iter__") and not isinstance(value, (str, bytes)):  # ListConfig & co.
        dims = list(value)
    else:
        raise ValueError(f"batch_size must be (), an int or a sequence of ints >= 1, got {value!r}")
    out = [_as_int(f"batch_size[{i}]", d, low=1) for i, d in enumerate(dims)]
    return torch.Size(out)


def _as_energy_range(value) -> tuple[int, int]:
    msg = "energy_init must be a sequence [low, high] of two integers with 1 <= low <= high"
    if isinstance(value, (str, bytes)) or not hasattr(value, "__iter__"):
        raise ValueError(f"{msg}, got {value!r}")
    if isinstance(value, torch.Tensor):
        value = value.tolist()
    items = list(value)
    if len(items) != 2:
        raise ValueError(f"{msg}, got {len(items)} value(s): {items!r}")
    low = _as_int("energy_init[0] (low)", items[0], low=1)
    high = _as_int("energy_init[1] (high)", items[1], low=1)
    if low > high:
        raise ValueError(f"{msg}, got a reversed range [{low}, {high}]")
    return low, high


def validate_config(
    size=30,
    uavs=10,
    max_steps=200,
    comm_range=4.0,
    explore_radius=0,
    energy_init=(20, 40),
    energy_cost=1,
    rescue_range=1.0,
    rescue_energy=20,
    new_cell_reward=10.0,
    barrier_penalty=10.0,
    global_scale=100.0,
    view_radius=1,
    sense_radius=5,
    batch_size=(),
    position_bits=None,
    beacon_radius=0,
    frontier_sensors=True,
    near_offsets=True,
    unexplored_beacon_radius=0,
    fault_rate=0.0,
    loss_prob=0.0,
    link_drop=0.0,
) -> EnvConfig:
    """Check every field; returns an :class:`EnvConfig` or raises ``ValueError``."""
    size = _as_int("size", size, low=1)
    n_cells = size * size
    uavs = _as_int("uavs", uavs, low=1, high=n_cells)
    max_steps = _as_int("max_steps", max_steps, low=1)
    comm_range = _as_real("comm_range", comm_range)
    explore_radius = _as_int("explore_radius", explore_radius, low=0)
    low, high = _as_energy_range(energy_init)
    energy_cost = _as_int("energy_cost", energy_cost, low=0)
    rescue_range = _as_real("rescue_range", rescue_range)
    rescue_energy = _as_int("rescue_energy", rescue_energy, low=0)
    new_cell_reward = _as_real("new_cell_reward", new_cell_reward, allow_inf=False)
    barrier_penalty = _as_real("barrier_penalty", barrier_penalty, allow_inf=False)
    global_scale = _as_real("global_scale", global_scale, strict=True)
    view_radius = _as_int("view_radius", view_radius, low=0)
    sense_radius = _as_int("sense_radius", sense_radius, low=0)
    beacon_radius = _as_int("beacon_radius", beacon_radius, low=0)
    frontier_sensors = _as_bool("frontier_sensors", frontier_sensors)
    near_offsets = _as_bool("near_offsets", near_offsets)
    unexplored_beacon_radius = _as_int("unexplored_beacon_radius", unexplored_beacon_radius, low=0)
    bits = _as_position_bits(size, position_bits)
    batch_size = _as_batch_size(batch_size)
    cap = 2 * n_cells + 1  # above any squared distance on the map
    return EnvConfig(
        size=size, uavs=uavs, max_steps=max_steps, comm_range=comm_range,
        explore_radius=explore_radius, energy_low=low, energy_high=high, energy_cost=energy_cost,
        rescue_range=rescue_range, rescue_energy=rescue_energy, new_cell_reward=new_cell_reward,
        barrier_penalty=barrier_penalty, global_scale=global_scale, view_radius=view_radius,
        sense_radius=sense_radius, position_bits=bits, batch_size=batch_size,
        comm_d2=_sq_threshold(comm_range, cap), rescue_d2=_sq_threshold(rescue_range, cap),
        beacon_radius=beacon_radius, frontier_sensors=frontier_sensors, near_offsets=near_offsets,
        unexplored_beacon_radius=unexplored_beacon_radius,
        fault_rate=_as_probability("fault_rate", fault_rate),
        loss_prob=_as_probability("loss_prob", loss_prob),
        link_drop=_as_probability("link_drop", link_drop),
    )

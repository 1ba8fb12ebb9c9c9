"""The environment's global state as one vector per world: what the QMIX mixer and the MAPPO
critic read (training only; the policies act on their local observations).

| key                        | dtype, shape              | role                          |
|----------------------------|---------------------------|-------------------------------|
| ``"explored"``               | bool ``[*B, L, L]``         | in: the swarm's explored map  |
| ``("agents", "position")``   | int64 ``[*B, N, 2]``        | in: divided by ``L - 1``       |
| ``("agents", "energy")``     | int64 ``[*B, N]``           | in: divided by the energy norm |
| ``("agents", "status")``     | bool ``[*B, N]``            | in: healthy                   |
| ``"state"``                  | float32 ``[*B, L*L + 4N]``  | out                           |

The map, positions, energies and health are everything the next step depends on besides the
random faults: the true state, as QMIX's mixer is given it (Rashid et al. 2018).
"""

from __future__ import annotations

import torch
from tensordict.nn import TensorDictModule
from torch import nn

from ergn_rl.envs.keys import ENERGY, POSITION, STATUS

STATE = "state"
EXPLORED = "explored"


def state_dim(size: int, n_agents: int) -> int:
    """The width of :class:`GlobalState`'s output."""
    return size * size + 4 * n_agents


class _StateNet(nn.Module):
    def __init__(self, size: int, energy_norm: int) -> None:
        super().__init__()
        self.pos_scale = 1.0 / max(size - 1, 1)
        self.energy_scale = 1.0 / max(energy_norm, 1)

    def forward(self, explored, position, energy, status) -> torch.Tensor:
        agents = torch.cat([position.float() * self.pos_scale,
                            energy.float().unsqueeze(-1) * self.energy_scale,
                            status.float().unsqueeze(-1)], -1)  # [*B, N, 4]
        return torch.cat([explored.float().flatten(-2), agents.flatten(-2)], -1)


class GlobalState(TensorDictModule):
    """Writes ``"state"`` (see the module's table); ``size`` is L, ``energy_norm`` the
    environment's energy scale (``EnvConfig.energy_norm``)."""

    def __init__(self, size: int, energy_norm: int) -> None:
        super().__init__(_StateNet(size, energy_norm),
                         in_keys=[EXPLORED, POSITION, ENERGY, STATUS], out_keys=[STATE])


__all__ = ["GlobalState", "STATE", "state_dim"]

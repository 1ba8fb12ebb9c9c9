"""PPO's critics: TorchRL ``MultiAgentMLP``s with parameters shared by the UAVs
(``algo.ppo.critic_depth`` x ``critic_hidden``, ReLU, as MAPPO's MLP).

| key                          | shape          | role                                     |
|------------------------------|----------------|------------------------------------------|
| ``"state"``                    | ``[*B, S]``      | in, MAPPO only (:mod:`.state`, S = L*L + 4N) |
| ``("agents", "observation")``  | ``[*B, N, O]``   | in                                       |
| ``("agents", "state_value")``  | ``[*B, N, 1]``   | out                                      |

MAPPO's critic reads the agent-specific global state ``concat(state, o_j)`` of every UAV j,
IPPO's its own observation ``o_j``.

**``state_once``** (``speed.fast_kernels``). MAPPO's first layer is
``W [s; o_j] + b = W_s s + (W_o o_j + b)``: with the switch the state's part ``W_s s`` is
computed once per world instead of once per UAV, and the ``[*B, N, S + O]`` concatenation is
never built. The parameters, the checkpoint and the function are the same; the value and its
gradients are equal to float rounding, not bit for bit (``docs/benchmarks.md`` has the cost).
"""

from __future__ import annotations

import torch
import torch.nn.functional as F
from tensordict.nn import TensorDictModule, TensorDictSequential
from torch import nn
from torchrl.modules import MultiAgentMLP

from ergn_rl.envs.keys import OBSERVATION
from ergn_rl.training.algorithms.state import STATE, GlobalState, state_dim

STATE_VALUE = ("agents", "state_value")


def _shared_mlp(inputs: int, n_agents: int, depth: int, num_cells: int, device) -> dict:
    """The ``MultiAgentMLP`` arguments of both critics: one value per UAV, shared parameters."""
    return dict(n_agent_inputs=inputs, n_agent_outputs=1, n_agents=n_agents, centralized=False,
                share_params=True, depth=depth, num_cells=num_cells, activation_class=nn.ReLU,
                device=device)


class AgentStateCritic(MultiAgentMLP):
    """A shared-parameter ``MultiAgentMLP`` over ``concat(state, o_j)`` called as
    ``critic(state [*B, S], obs [*B, N, O]) -> [*B, N, 1]``; ``state_once``: see the module.

    Examples:
        >>> critic = AgentStateCritic(940, 60, 10, depth=2, num_cells=64, state_once=True)
        >>> critic(torch.zeros(4, 940), torch.zeros(4, 10, 60)).shape
        torch.Size([4, 10, 1])
    """

    def __init__(self, state_width: int, obs_width: int, n_agents: int, *, depth: int,
                 num_cells: int, device=None, state_once: bool = False) -> None:
        super().__init__(**_shared_mlp(state_width + obs_width, n_agents, depth, num_cells,
                                       device))
        self.state_width, self.state_once = state_width, state_once

    def forward(self, state: torch.Tensor, obs: torch.Tensor) -> torch.Tensor:
        if not self.state_once:
            per_uav = state.unsqueeze(-2).expand(*obs.shape[:-1], state.shape[-1])
            return super().forward(torch.cat([per_uav, obs], -1))
        net = self._empty_net  # what MultiAgentMLP's own forward runs with shared parameters
        with self.params.to_module(net, preserve_module_state=False):
            first, *rest = net
            w_state, w_obs = first.weight.split([self.state_width, obs.shape[-1]], -1)
            x = F.linear(obs, w_obs, first.bias) + F.linear(state, w_state).unsqueeze(-2)
            for layer in rest:
                x = layer(x)
        return x


def make_critic(name: str, probe, ppo, device, state_once: bool = False) -> TensorDictModule:
    """``mappo``: :class:`GlobalState` then :class:`AgentStateCritic`; ``ippo``: a
    ``MultiAgentMLP`` over the observation. ``probe`` is the env (its sizes)."""
    n, width = probe.n_agents, probe.obs_dim
    depth, cells = int(ppo.critic_depth), int(ppo.critic_hidden)
    if name != "mappo":
        mlp = MultiAgentMLP(**_shared_mlp(width, n, depth, cells, device))
        return TensorDictSequential(TensorDictModule(mlp, in_keys=[OBSERVATION],
                                                     out_keys=[STATE_VALUE]),
                                    selected_out_keys=[STATE_VALUE])
    size = probe.config.size
    critic = AgentStateCritic(state_dim(size, n), width, n, depth=depth, num_cells=cells,
                              device=device, state_once=state_once)
    return TensorDictSequential(GlobalState(size, probe.config.energy_norm),
                                TensorDictModule(critic, in_keys=[STATE, OBSERVATION],
                                                 out_keys=[STATE_VALUE]),
                                selected_out_keys=[STATE_VALUE])


__all__ = ["AgentStateCritic", "make_critic", "STATE_VALUE"]

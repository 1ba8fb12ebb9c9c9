"""Epsilon-greedy exploration whose exploratory actions can come from a scripted guide.

With ``train.explore_policy=random`` the trainer uses TorchRL's ``EGreedyModule``: with
probability epsilon a UAV takes a uniformly random action. With ``frontier`` it uses
:class:`GuidedEGreedy`: with probability epsilon a UAV takes the action of the scripted
frontier explorer (:mod:`ergn_rl.policies.scripted`), except for a ``uniform`` fraction of those
draws which stay uniformly random. Rescues are rare under random actions (about 1 per episode at
the paper's scale, against 73 for the frontier explorer), so the guide fills the replay buffer
with the transitions that teach them; the learned greedy policy never sees the guide at test time.
"""

from __future__ import annotations

import torch
from tensordict import TensorDictBase
from tensordict.nn import TensorDictModuleBase
from torchrl.envs.utils import ExplorationType, exploration_type


class GuidedEGreedy(TensorDictModuleBase):
    """Replace each UAV's action, with probability ``eps``, by the guide's (or a random) one.

    | reads                                     | writes                   |
    |-------------------------------------------|--------------------------|
    | ``action_key`` [*B, N] + the guide's inputs | ``action_key`` [*B, N]     |

    Args:
        guide: a TensorDictModule writing ``action_key`` (e.g. ``FrontierExplorer()``).
        eps_init: initial epsilon (the trainer sets ``self.eps`` each batch).
        uniform: fraction of the exploratory draws that are uniformly random instead.
        n_actions: size of the discrete action space.
    """

    def __init__(self, guide: TensorDictModuleBase, eps_init: float = 1.0, uniform: float = 0.3,
                 n_actions: int = 5, action_key=("agents", "action"), device=None) -> None:
        super().__init__()
        self.guide = guide
        self.uniform = float(uniform)
        self.n_actions = n_actions
        self.action_key = action_key
        self.in_keys = [action_key, *guide.in_keys]
        self.out_keys = [action_key]
        self.register_buffer("eps", torch.as_tensor(float(eps_init), device=device))

    def forward(self, td: TensorDictBase) -> TensorDictBase:
        if exploration_type() not in (ExplorationType.RANDOM, None):
            return td
        action = td.get(self.action_key)
        guided = self.guide(td.select(*self.guide.in_keys).clone(False)).get(self.action_key)
        random = torch.randint(self.n_actions, action.shape, device=action.device)
        explore = torch.rand(action.shape, device=action.device) < self.eps
        use_random = torch.rand(action.shape, device=action.device) < self.uniform
        choice = torch.where(use_random, random, guided.to(action.dtype))
        td.set(self.action_key, torch.where(explore, choice, action))
        return td

"""Epsilon-greedy exploration whose exploratory actions can come from a scripted guide.

With ``explore.guide=random`` the trainer uses TorchRL's ``EGreedyModule``: with
probability epsilon a UAV takes a uniformly random action. With ``frontier`` it uses
:class:`GuidedEGreedy`: with probability epsilon a UAV takes the action of the scripted
frontier explorer (:mod:`ergn_rl.policies.scripted`), except for a ``uniform`` fraction of those
draws which stay uniformly random. Rescues are rare under random actions (about 1 per episode at
the paper's scale, against 73 for the frontier explorer), so the guide fills the replay buffer
with the transitions that teach them; the learned greedy policy never sees the guide at test time.

The explore and uniform draws come first, so the guide decides only for the UAVs that take its
action (``eps * (1 - uniform)`` of them: 3.5 % at the epsilon floor 0.05), through its optional
``mask_key`` input (``("agents", "guide_mask")`` for :class:`~ergn_rl.policies.FrontierExplorer`),
and is not called at all when none does. The random stream is the same as before that change
(one ``randint`` and two ``rand`` draws of the action's shape per call, in that order), and so
are the actions.

With ``record_key`` (``td.margin_coef > 0``, the ``guide_margin`` recipe) the guide decides for
every UAV at every step and its actions are written to ``record_key`` (:data:`GUIDE_ACTION`), so
the replay buffer holds the guide's choice beside the action taken, for the loss's large-margin
term (:class:`~ergn_rl.training.fused_loss.FusedDQNLoss`). The random stream and the actions
taken are the same as without it.
"""

from __future__ import annotations

import torch
from tensordict import TensorDictBase
from tensordict.nn import TensorDictModuleBase
from torchrl.envs.utils import ExplorationType, exploration_type

from ergn_rl.envs.keys import ACTION, GROUP

GUIDE_ACTION = (GROUP, "guide_action")  # int64 [*B, N]: the guide's action for every UAV


class GuidedEGreedy(TensorDictModuleBase):
    """Replace each UAV's action, with probability ``eps``, by the guide's (or a random) one.

    | reads                                     | writes                   |
    |-------------------------------------------|--------------------------|
    | ``action_key`` [*B, N] + the guide's inputs | ``action_key`` [*B, N]     |
    |                                           | ``record_key`` [*B, N] (if set) |

    Args:
        guide: a TensorDictModule writing ``action_key`` (e.g. ``FrontierExplorer()``).
        eps_init: initial epsilon (the trainer sets ``self.eps`` each batch).
        uniform: fraction of the exploratory draws that are uniformly random instead.
        n_actions: size of the discrete action space.
        record_key: where to write the guide's action for every UAV (``None``: not recorded;
            then the guide decides only for the UAVs that take its action).
    """

    def __init__(self, guide: TensorDictModuleBase, eps_init: float = 1.0, uniform: float = 0.3,
                 n_actions: int = 5, action_key=ACTION, device=None, record_key=None) -> None:
        super().__init__()
        self.guide = guide
        self.uniform = float(uniform)
        self.n_actions = n_actions
        self.action_key = action_key
        self.record_key = record_key
        self.in_keys = [action_key, *guide.in_keys]
        self.out_keys = [action_key] + ([record_key] if record_key is not None else [])
        self.register_buffer("eps", torch.as_tensor(float(eps_init), device=device))

    def forward(self, td: TensorDictBase) -> TensorDictBase:
        if exploration_type() not in (ExplorationType.RANDOM, None):
            return td
        action = td.get(self.action_key)
        random = torch.randint(self.n_actions, action.shape, device=action.device)
        explore = torch.rand(action.shape, device=action.device) < self.eps
        use_random = torch.rand(action.shape, device=action.device) < self.uniform
        choice = torch.where(use_random, random, action)
        need = explore & ~use_random
        if self.record_key is not None:
            guided = self._guided(td, None).to(action.dtype)
            td.set(self.record_key, guided)
            choice = torch.where(need, guided, choice)
        elif bool(need.any()):
            choice = torch.where(need, self._guided(td, need).to(action.dtype), choice)
        td.set(self.action_key, torch.where(explore, choice, action))
        return td

    def _guided(self, td: TensorDictBase, need: torch.Tensor | None) -> torch.Tensor:
        """The guide's actions; a guide with a ``mask_key`` decides only for ``need`` (``None``:
        every UAV)."""
        sub = td.select(*self.guide.in_keys).clone(False)
        mask_key = getattr(self.guide, "mask_key", None)
        if mask_key is not None and need is not None:
            sub.set(mask_key, need)
        return self.guide(sub).get(self.action_key)

"""Decentralised action noise at test time: each UAV tosses its own coin.

The greedy policies can lock into loops (two UAVs chasing the same frontier, a UAV pacing
beside a wall). :class:`ActionNoise` breaks them the way a real swarm could, with no
communication: after the wrapped policy acts, **every UAV of every world independently**
replaces its action by a uniformly random one (of the ``n_actions``, its own greedy action
included) with probability ``epsilon``::

    >>> from ergn_rl.policies import load_policy
    >>> from ergn_rl.policies.noise import ActionNoise, noise_seed
    >>> policy, env = load_policy("docs/results/best_recipe/runs/q_ergn_guide_margin_s0/"
    ...                           "policy.pt", batch_size=[8], seed=777)
    >>> noisy = ActionNoise(policy, epsilon=0.01, seed=noise_seed(777))
    >>> env.rollout(50, noisy)["next", "coverage"].shape
    torch.Size([8, 50, 1])

| key                                  | in / out | shape                               |
|--------------------------------------|----------|-------------------------------------|
| the wrapped policy's ``in_keys``     | in       | as the policy reads them            |
| ``action_key`` (``agents, action``)  | out      | ``[*B, N]`` long (index layout), or |
|                                      |          | ``[*B, N, n_actions]`` (one-hot)    |
| the wrapped policy's other outputs   | out      | unchanged (Q-values, LSTM state)    |

The layout is read from the tensordict that holds ``action_key`` (the env's ``"agents"``
entry has batch ``[*B, N]``): an action of that shape is an index, one with an extra last
dimension of size ``n_actions`` is one-hot. The coins and the random actions come from the
module's own ``torch.Generator`` (on the policy's device), seeded with ``seed``, so a rollout
is reproducible and the global RNG is left alone. ``epsilon=0`` draws nothing: the output is
the policy's, bit for bit.

Why not TorchRL's ``EGreedyModule`` (torchrl 0.x ``modules/tensordict_module/exploration.py``,
as installed): with a nested key such as ``("agents", "action")`` it does toss one coin per
UAV (``torch.rand(action_tensordict.shape)`` over the ``[*B, N]`` ``"agents"`` entry; with a
top-level key it would be one per world), but it acts only when the exploration type is
``RANDOM`` (or unset), and every evaluation rollout here runs under ``DETERMINISTIC``
(:func:`ergn_rl.evaluation.rollout.rollout`), where it returns the greedy action unchanged. It
also draws from the global RNG (``torch.rand`` and ``spec.rand()`` take no generator), so its
noise could not be seeded apart from everything else. Hence this small module.

Scripted policies may be wrapped too: they write the same key (``python -m ergn_rl.evaluate
algo=local_frontier act_epsilon=0.01`` measures the same idea on the scripted explorer).
"""

from __future__ import annotations

import torch
from tensordict import TensorDictBase
from tensordict.nn import TensorDictModuleBase

from ergn_rl.envs.keys import ACTION, NUM_ACTIONS

#: added to the evaluation seed to seed the noise: the env's generator is seeded with the
#: evaluation seed itself, and the two streams must not be the same sequence
NOISE_SEED_OFFSET = 0x9E3779B9


def noise_seed(eval_seed: int) -> int:
    """The noise generator's seed for an evaluation seeded with ``eval_seed``."""
    return int(eval_seed) + NOISE_SEED_OFFSET


def check_epsilon(epsilon) -> float:
    """``epsilon`` as a float in [0, 1]; a one-line ``ValueError`` otherwise."""
    ok = isinstance(epsilon, (int, float)) and not isinstance(epsilon, bool) \
        and 0.0 <= float(epsilon) <= 1.0
    if not ok:
        raise ValueError(f"invalid value: act_epsilon={epsilon!r}; allowed: a number in [0, 1]")
    return float(epsilon)


def _device_of(policy: torch.nn.Module) -> torch.device:
    param = next(iter(policy.parameters()), None)
    return param.device if param is not None else torch.device("cpu")


class ActionNoise(TensorDictModuleBase):
    """``policy``, then each UAV's action replaced by a uniform random one with probability
    ``epsilon`` (per world and per UAV, independently; see the module docstring).

    Args:
        policy: a TensorDictModule writing ``action_key`` (a greedy ``QValueActor``, a
            scripted policy).
        epsilon: the probability, in [0, 1], that a UAV's action is replaced at a step.
        seed: the seed of the module's own generator (:func:`noise_seed` of the evaluation's).
        action_key: where the action is.
        n_actions: how many actions there are (the random action is uniform over them).
        device: where the generator lives (default: the policy's parameters', else CPU).
    """

    def __init__(self, policy: TensorDictModuleBase, epsilon: float, seed: int = 0,
                 action_key=ACTION, n_actions: int = NUM_ACTIONS, device=None) -> None:
        super().__init__()
        self.policy = policy
        self.epsilon = check_epsilon(epsilon)
        self.action_key = action_key
        self.n_actions = int(n_actions)
        self.in_keys = list(policy.in_keys)
        self.out_keys = list(dict.fromkeys([*policy.out_keys, action_key]))
        device = torch.device(device) if device is not None else _device_of(policy)
        self.generator = torch.Generator(device=device).manual_seed(int(seed))

    def forward(self, td: TensorDictBase) -> TensorDictBase:
        td = self.policy(td)
        if self.epsilon == 0.0:
            return td
        action = td.get(self.action_key)
        holder = td.get(self.action_key[:-1]) if isinstance(self.action_key, tuple) \
            and len(self.action_key) > 1 else td
        one_hot = action.dim() == holder.batch_dims + 1 and action.shape[-1] == self.n_actions
        shape = action.shape[:-1] if one_hot else action.shape
        gen, dev = self.generator, self.generator.device
        flip = torch.rand(shape, generator=gen, device=dev) < self.epsilon
        random = torch.randint(self.n_actions, shape, generator=gen, device=dev)
        flip, random = flip.to(action.device), random.to(action.device)
        if one_hot:
            random = torch.nn.functional.one_hot(random, self.n_actions).to(action.dtype)
            flip = flip.unsqueeze(-1)
        td.set(self.action_key, torch.where(flip, random.to(action.dtype), action))
        return td


def with_action_noise(policy: TensorDictModuleBase, epsilon: float, seed: int,
                      **kwargs) -> TensorDictModuleBase:
    """``policy`` itself for ``epsilon == 0`` (today's greedy evaluation, untouched), else
    ``ActionNoise(policy, epsilon, noise_seed(seed))``; ``seed`` is the evaluation's seed."""
    if check_epsilon(epsilon) == 0.0:
        return policy
    return ActionNoise(policy, epsilon, noise_seed(seed), **kwargs)

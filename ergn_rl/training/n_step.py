"""n-step returns for the replay buffer (Sutton 1988; Rainbow's "multi-step" component).

Each collected transition ``t`` of a batch ``[*B, T]`` (``T``: the collector's time steps) is
rewritten to look ``m = min(n, steps to the episode's end, steps to the batch's end)`` steps
ahead::

    train_reward_t <- sum_{k < m} gamma**k * train_reward_{t+k}
    next_t         <- next_{t+m-1}          (observation, graph, LSTM state, done flags)
    steps_to_next_obs_t = m                 (the TD target discounts the bootstrap by gamma**m)

The window stops at the first step whose ``done`` is set (that step's reward is included), so
no return crosses an episode boundary; at the end of a batch it is cut short (a shorter return
whose bootstrap covers the rest, not a truncated one). As in Rainbow, the returns are not
corrected for the exploratory actions inside the window (the usual price of faster credit).
TorchRL's ``MultiStep`` postproc does the same for one world-level reward; here rewards are per
agent (``[*B, T, N, 1]`` under ``("next", "agents", ...)``) and ``DQNLoss``'s TD(0) estimator
reads the per-agent ``steps_to_next_obs`` key instead
(see :func:`ergn_rl.training.builders.make_loss`).

| reads                                            | writes                                 |
|--------------------------------------------------|----------------------------------------|
| ``("next", "agents", "train_reward")`` [*B,T,N,1] | the same key: the n-step return        |
| ``("next", "agents", "done")`` [*B,T,N,1]         | every ``"next"`` entry, shifted        |
|                                                  | ``("agents", "steps_to_next_obs")``    |
|                                                  | float [*B,T,N,1]                       |
"""

from __future__ import annotations

import torch
from tensordict import TensorDictBase

REWARD_KEY = ("next", "agents", "train_reward")
DONE_KEY = ("next", "agents", "done")
STEPS_KEY = ("agents", "steps_to_next_obs")


def _ahead(x: torch.Tensor, k: int, dim: int) -> torch.Tensor:
    """``x`` shifted ``k`` steps back along ``dim`` (entry ``t`` holds ``x[t+k]``), zero-padded."""
    if k == 0:
        return x
    pad = torch.zeros_like(x.narrow(dim, 0, k))
    return torch.cat([x.narrow(dim, k, x.shape[dim] - k), pad], dim)


def n_step_returns(td: TensorDictBase, n_steps: int, gamma: float) -> TensorDictBase:
    """Rewrite the transitions of ``td`` (batch ``[*B, T]``, time last) as ``n_steps``-step
    transitions; returns a new tensordict (``td`` itself is left as it was).

    Example:
        >>> import torch
        >>> from tensordict import TensorDict
        >>> reward = torch.tensor([1.0, 2.0, 3.0, 4.0]).view(1, 4, 1, 1)
        >>> done = torch.tensor([False, False, True, False]).view(1, 4, 1, 1)
        >>> td = TensorDict({"next": {"t": torch.arange(4).view(1, 4), "agents": TensorDict(
        ...     {"train_reward": reward, "done": done}, [1, 4, 1])}}, [1, 4])
        >>> out = n_step_returns(td, 3, 0.5)
        >>> out["next", "agents", "train_reward"].flatten().tolist()  # stops at the done step
        [2.75, 3.5, 3.0, 4.0]
        >>> out["next", "t"].flatten().tolist()
        [2, 2, 2, 3]
    """
    if n_steps < 1:
        raise ValueError(f"n_steps must be an integer >= 1, got {n_steps}")
    if n_steps == 1:
        return td
    time_dim = td.batch_dims - 1
    reward = td.get(REWARD_KEY)
    done = td.get(DONE_KEY).to(torch.bool)
    horizon = td.shape[-1]
    ret = torch.zeros_like(reward)
    steps = torch.zeros(reward.shape, dtype=torch.long, device=reward.device)
    open_ = torch.ones_like(done)  # the window of step t still accumulates
    for k in range(min(n_steps, horizon)):
        in_batch = torch.ones_like(done)
        if k:
            in_batch.narrow(time_dim, horizon - k, k).fill_(False)
        take = open_ & in_batch
        ret = ret + (gamma ** k) * _ahead(reward, k, time_dim) * take
        steps = steps + take
        open_ = take & ~_ahead(done, k, time_dim)
    # the "next" entries of step t + m - 1 (m is the same for every agent of a world)
    flat = td.reshape(-1, horizon)
    world_steps = steps.reshape(flat.shape[0], horizon, -1)[..., 0]  # [W, T]
    last = torch.arange(horizon, device=steps.device) + world_steps - 1
    rows = torch.arange(flat.shape[0], device=steps.device).unsqueeze(-1)
    out = flat.clone(False)
    out.set("next", flat.get("next")[rows, last])
    out = out.reshape(td.shape)
    out.set(REWARD_KEY, ret)
    out.set(STEPS_KEY, steps.to(reward.dtype))
    return out


__all__ = ["n_step_returns", "STEPS_KEY"]

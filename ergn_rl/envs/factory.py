"""Build the environment the policies run in: the vectorised world plus the transforms that
training, evaluation and the loader all need, from plain scenario fields."""

from __future__ import annotations

from collections.abc import Mapping

import torch
from torchrl.envs import Compose, InitTracker, RewardSum, TransformedEnv

from .keys import EPISODE_RETURN, REWARD
from .uav_env import UAVExplorationEnv


def scenario_fields(env_cfg: Mapping) -> dict:
    """The scenario fields of an ``env`` config node (everything but ``batch``) as plain Python
    values; accepts an omegaconf ``DictConfig`` or a dict."""
    if hasattr(env_cfg, "_metadata"):  # an omegaconf node: resolve interpolations
        from omegaconf import OmegaConf

        fields = OmegaConf.to_container(env_cfg, resolve=True)
    else:
        fields = dict(env_cfg)
    fields.pop("batch", None)
    return fields


def make_env(scenario: Mapping, batch: int, device: str | torch.device = "cpu",
             seed: int | None = None, primers: tuple = ()) -> TransformedEnv:
    """``UAVExplorationEnv(**scenario, batch_size=[batch])`` plus the transforms every pipeline
    uses.

    ``InitTracker`` writes ``"is_init"`` (the LSTM resets on it), ``RewardSum`` accumulates the
    per-agent episode return at ``("agents", "episode_reward")``, and ``primers`` (from
    :func:`ergn_rl.policies.value_net_primers`) put zero recurrent states in every reset.

    Example:
        >>> env = make_env({"size": 8, "uavs": 3}, batch=4, seed=0)
        >>> env.rollout(5)["next", "agents", "episode_reward"].shape
        torch.Size([4, 5, 3, 1])
    """
    base = UAVExplorationEnv(**dict(scenario), batch_size=[batch], device=device, seed=seed)
    transforms = [InitTracker(), RewardSum(in_keys=[REWARD], out_keys=[EPISODE_RETURN])]
    transforms += [p.clone() for p in primers]
    return TransformedEnv(base, Compose(*transforms))

"""Checkpoints of a training run, and resuming from one.

The file format (atomic writes, versions, :func:`~ergn_rl.policies.checkpoint.upgrade`) lives
in :mod:`ergn_rl.policies.checkpoint`; this module decides what a *training* checkpoint holds
and how a run continues from it:

- :func:`resume_config`: the saved config with this command's explicit overrides on top
  (``resume=RUN total_frames...``); the network's shape may not change (nor, for a mixer or a
  centralised critic, the map size and the swarm size their global state has).
- :func:`training_payload` / :func:`restore`: the state saved and restored (weights, target,
  optimizer, counters, RNG, training time). With ``loop.exact_resume`` ``last.pt`` also holds
  the loop's state and names a replay dump (:mod:`ergn_rl.training.loop_state`); without it a
  resumed run refills ``loop.init_random_frames`` world-steps before it learns again.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

from omegaconf import DictConfig, OmegaConf

from ergn_rl.config import ConfigError, apply_cli_overrides
from ergn_rl.policies.checkpoint import (
    config_of,
    load_checkpoint,
    resolve_checkpoint_path,
    rng_state,
    set_rng_state,
)
from ergn_rl.policies.factory import POLICY_GRADIENT, VALUE_DECOMPOSITION
from ergn_rl.policies.loader import MODEL_FIELDS

#: besides the policy network's :data:`MODEL_FIELDS`: the shapes of the mixer and the critic
TRAINING_MODEL_FIELDS = (*(f"algo.{f}" for f in MODEL_FIELDS), "algo.mixing_embed_dim",
                         "algo.ppo.critic_hidden", "algo.ppo.critic_depth",
                         "algo.ppo.value_norm")
#: the mixer and the MAPPO critic read the global state: built for one map and one swarm
STATE_FIELDS = ("env.uavs", "env.size")


@dataclass
class Counters:
    frames: int = 0
    updates: int = 0
    iteration: int = 0
    episodes: int = 0


def resume_config(cfg: DictConfig, overrides: list[str]) -> tuple[DictConfig, dict, Path]:
    """``(config, checkpoint, run_dir)`` to continue ``cfg.resume``: the saved config with the
    command line's explicit fields applied; a change of the network's shape is refused."""
    ckpt = load_checkpoint(cfg.resume)
    saved = config_of(ckpt)
    merged = apply_cli_overrides(saved, cfg, overrides, skip=("resume",))
    fixed = TRAINING_MODEL_FIELDS
    if saved.algo.name in VALUE_DECOMPOSITION + POLICY_GRADIENT:
        fixed += STATE_FIELDS
    for field in fixed:
        before, after = OmegaConf.select(saved, field), OmegaConf.select(merged, field)
        if before != after:
            raise ConfigError(f"invalid config: {field}={after!r} cannot change on resume "
                              f"(the checkpoint has {before!r})")
    path = resolve_checkpoint_path(cfg.resume)
    merged.resume = str(path)
    return merged, ckpt, path.parent.parent


def training_payload(cfg: DictConfig, value_net, loss_module, optimizer, epsilon: float,
                     counters: Counters, train_seconds: float) -> dict:
    """Everything a resumed run needs (see the table of :mod:`ergn_rl.policies.checkpoint`)."""
    return {"config": OmegaConf.to_yaml(cfg, resolve=True), "value_net": value_net.state_dict(),
            "loss": loss_module.state_dict(), "optimizer": optimizer.state_dict(),
            "epsilon": float(epsilon), "counters": vars(counters).copy(), "rng": rng_state(),
            "train_seconds": float(train_seconds)}


def restore(ckpt: dict, value_net, loss_module, optimizer) -> tuple[Counters, float]:
    """Load a training checkpoint's state; returns ``(counters, training seconds so far)``."""
    value_net.load_state_dict(ckpt["value_net"])
    loss_module.load_state_dict(moved_critic_keys(ckpt["loss"]))
    optimizer.load_state_dict(ckpt["optimizer"])
    set_rng_state(ckpt["rng"])
    return Counters(**ckpt["counters"]), float(ckpt["train_seconds"])


#: MAPPO checkpoints saved before its critic read the state and the observation itself: the
#: critic's MLP was stage 2 of the critic (after a concatenation stage), now stage 1
_OLD_CRITIC, _NEW_CRITIC = "critic_network_params.module.2.", "critic_network_params.module.1."


def moved_critic_keys(loss_state: dict) -> dict:
    """The loss's ``state_dict`` with an older MAPPO critic's keys renamed to today's (no other
    loss has a third critic stage)."""
    return {(_NEW_CRITIC + k[len(_OLD_CRITIC):] if k.startswith(_OLD_CRITIC) else k): v
            for k, v in loss_state.items()}


def next_multiple(frames: int, every: int) -> int:
    """The next periodic checkpoint's frame count after ``frames`` (0: none)."""
    return 0 if not every else (frames // every + 1) * every

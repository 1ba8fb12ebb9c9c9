"""Factories that turn the config groups into TorchRL objects. Each one is small and importable,
so a worker process (``MultiSyncCollector``) or another project can rebuild the same pieces.

| function           | reads            | builds                                              |
|--------------------|------------------|-----------------------------------------------------|
| make_exploration   | ``explore``        | ``EGreedyModule`` or the guided one, after the actor  |
| epsilon_at         | ``explore, loop``  | epsilon for a frame count                           |
| make_loss          | ``td, speed``      | fused ``DQNLoss`` (+ margin) + target updater         |
| make_target_updater | ``td``            | ``SoftUpdate`` (foreach) or ``HardUpdate`` of a loss  |
| speed_of           | ``speed``          | the run's speed switches (all off if it has none)     |
| make_optimizer     | ``optim, speed``   | Adam (fused or not)                                   |
| update_precision   | ``speed``          | the loss forward's autocast context                   |
| make_postproc      | ``reward, env``    | per-agent done flags, then the shaped TD reward     |
| make_collector     | ``collector``      | ``Collector`` / ``MultiSyncCollector`` / Ray          |
"""

from __future__ import annotations

import contextlib
import functools

import torch
from omegaconf import DictConfig, OmegaConf
from tensordict.nn import TensorDictSequential
from torchrl.collectors import Collector, MultiSyncCollector
from torchrl.modules import EGreedyModule
from torchrl.objectives import HardUpdate

from ergn_rl.envs import make_env, scenario_fields, validate_config
from ergn_rl.envs.keys import (
    ACTION,
    ACTION_VALUE,
    AGENT_DONE,
    AGENT_TERMINATED,
    CHOSEN_ACTION_VALUE,
    TRAIN_REWARD,
)
from ergn_rl.policies.scripted import FrontierExplorer
from ergn_rl.training.agent_done import AgentDone, Postproc
from ergn_rl.training.exploration import GUIDE_ACTION, GuidedEGreedy
from ergn_rl.training.fused_loss import ForeachSoftUpdate, FusedDQNLoss
from ergn_rl.training.n_step import STEPS_KEY
from ergn_rl.training.reward import TrainingReward


def make_exploration(actor, action_spec, explore: DictConfig, device,
                     record_guide: bool = False) -> tuple:
    """``actor`` followed by epsilon-greedy; returns ``(explore_policy, egreedy)``.
    Epsilon is set by the loop from the frame count (:func:`epsilon_at`). ``record_guide``
    (with ``guide=frontier``): the guide's action for every UAV goes to ``GUIDE_ACTION``."""
    if explore.guide == "frontier":
        egreedy = GuidedEGreedy(FrontierExplorer(), float(explore.eps_init),
                                uniform=float(explore.guide_uniform), action_key=ACTION,
                                device=device,
                                record_key=GUIDE_ACTION if record_guide else None)
    else:
        egreedy = EGreedyModule(action_spec, eps_init=float(explore.eps_init),
                                eps_end=float(explore.eps_end),
                                annealing_num_steps=max(int(explore.eps_frames), 1),
                                action_key=ACTION, device=device)
    return TensorDictSequential(actor, egreedy), egreedy


def epsilon_at(frames: int, explore: DictConfig, init_random_frames: int) -> float:
    """1.0 while filling the buffer, then linear from ``eps_init`` to ``eps_end`` over
    ``eps_frames`` world-steps (paper eq. 20-21, per frame rather than per episode)."""
    if frames < init_random_frames:
        return 1.0
    if explore.eps_frames == 0:
        return float(explore.eps_end)
    progress = min((frames - init_random_frames) / int(explore.eps_frames), 1.0)
    return float(explore.eps_init + (explore.eps_end - explore.eps_init) * progress)


def make_loss(actor, td: DictConfig, fast_kernels: bool = False
              ) -> tuple[FusedDQNLoss, ForeachSoftUpdate | HardUpdate]:
    """TorchRL's ``DQNLoss`` (as :class:`FusedDQNLoss`: the same losses and gradients, bit for
    bit, with the duplicated work of an update taken out) wired to the agents' keys, plus its
    target-network updater; ``td.margin_coef > 0`` adds the large-margin term toward the
    recorded guide actions; ``fast_kernels`` (``speed.fast_kernels``) is the loss's
    ``exact=False`` (equal to float rounding)."""
    loss = FusedDQNLoss(actor, loss_function=td.loss, delay_value=True,
                        double_dqn=bool(td.double_dqn), action_space="categorical",
                        margin_coef=float(td.margin_coef), margin=float(td.margin),
                        guide_action_key=GUIDE_ACTION, exact=not fast_kernels)
    loss.set_keys(action=ACTION, action_value=ACTION_VALUE, value=CHOSEN_ACTION_VALUE,
                  reward=TRAIN_REWARD, done=AGENT_DONE, terminated=AGENT_TERMINATED)
    loss.make_value_estimator(gamma=float(td.gamma))
    if int(td.n_step) > 1:  # the TD target discounts by gamma ** m per transition
        loss.value_estimator.set_keys(steps_to_next_obs=STEPS_KEY)
    return loss, make_target_updater(loss, td)


def make_target_updater(loss, td: DictConfig) -> ForeachSoftUpdate | HardUpdate:
    """``td.target_update``: Polyak averaging (``td.tau``) or a hard copy every
    ``td.hard_update_interval`` updates, of every target network of ``loss``."""
    if td.target_update == "soft":
        return ForeachSoftUpdate(loss, tau=float(td.tau))
    return HardUpdate(loss, value_network_update_interval=int(td.hard_update_interval))


#: the ``speed`` group of a config saved before it existed: every switch off
SPEED_EXACT = {"fused_adam": False, "fast_kernels": False, "autocast": None}


def speed_of(cfg: DictConfig) -> DictConfig:
    """The run's ``speed`` group, or :data:`SPEED_EXACT` for a config that has none."""
    return cfg.get("speed") or OmegaConf.create(SPEED_EXACT)


def make_optimizer(loss, optim: DictConfig, speed: DictConfig) -> torch.optim.Adam:
    """Adam over the loss's parameters; ``speed.fused_adam``: its fused kernel."""
    fused = {"fused": True} if speed.fused_adam else {}
    return torch.optim.Adam(loss.parameters(), lr=float(optim.lr), **fused)


def update_precision(speed: DictConfig, device: torch.device):
    """The context the loss's forward runs in: ``speed.autocast=bf16`` is bfloat16 autocast
    (the backward then follows the recorded dtypes), ``null`` full float32."""
    if speed.autocast == "bf16":
        return torch.autocast(device_type=device.type, dtype=torch.bfloat16)
    return contextlib.nullcontext()


def make_postproc(reward: DictConfig, env: DictConfig) -> Postproc:
    """Per-agent done flags, then the TD-target reward (:class:`TrainingReward`); the rescue
    threshold is the environment's own (``rescue_d2`` of its validated config)."""
    scenario = validate_config(**scenario_fields(env))
    shaping = TrainingReward(reward.scale, team=reward.team, rescuer_bonus=reward.rescuer_bonus,
                             stranded_bonus=reward.stranded_bonus, rescue_d2=scenario.rescue_d2,
                             energy_cost=scenario.energy_cost)
    return Postproc(AgentDone(), shaping)


def make_collector(cfg: DictConfig, env, explore_policy, frames: int, primers: tuple, device,
                   postproc: Postproc):
    """``collector.kind``: ``sync`` (one env in this process), ``multi_sync`` (worker
    processes) or ``ray`` (remote collectors). All run ``postproc`` in this process."""
    common = dict(frames_per_batch=int(cfg.loop.frames_per_batch), total_frames=frames)
    kind = cfg.collector.kind
    if kind == "sync":
        return Collector(env, explore_policy, device=device, postproc=postproc,
                         auto_register_policy_transforms=False, **common)
    factory = functools.partial(make_env, scenario_fields(cfg.env), int(cfg.env.batch), "cpu",
                                None, tuple(primers))
    if kind == "ray":
        from ergn_rl.training.ray_collector import make_ray_collector

        return make_ray_collector(factory, explore_policy, workers=int(cfg.collector.workers),
                                  address=cfg.collector.address, postproc=postproc,
                                  device="cpu", seed=int(cfg.seed), **common)
    collector = MultiSyncCollector([factory] * int(cfg.collector.workers), explore_policy,
                                   device="cpu", postproc=postproc,
                                   auto_register_policy_transforms=False, **common)
    collector.set_seed(int(cfg.seed))
    return collector


__all__ = ["make_exploration", "epsilon_at", "make_loss", "make_target_updater",
           "make_optimizer", "update_precision",
           "make_postproc", "make_collector"]

"""MAPPO (Yu et al. 2022) and IPPO (de Witt et al. 2020) from TorchRL's parts: ``MAPPOLoss`` /
``IPPOLoss`` (clipped PPO), GAE, ``PopArtValueNorm``, a ``ProbabilisticActor`` over a
categorical distribution whose logits come from one of the package's bodies (``algo.body``),
parameters shared by the UAVs.

| piece      | MAPPO / IPPO                                                               |
|------------|----------------------------------------------------------------------------|
| actor      | body -> head -> ``("agents", "logits")`` ``[*B, N, 5]`` -> ``Categorical``        |
| critic     | ``MultiAgentMLP`` (shared) -> ``("agents", "state_value")`` ``[*B, N, 1]``;         |
|            | MAPPO reads the agent-specific global state ``concat(state, o_j)``            |
|            | (:mod:`.critic`; ``speed.fast_kernels``: the state's part once per world),     |
|            | IPPO its own observation ``o_j``                                           |
| data path  | the collector batch itself (on-policy); GAE on it once                      |
|            | (``algo.ppo.gamma``, ``lmbda``) over the recipe's per-UAV training reward     |
| update     | ``algo.ppo.epochs`` passes over the batch, ``algo.ppo.minibatches`` shuffled   |
|            | minibatches of world-steps each                                            |
| collection | the actor, sampling; greedy evaluation is the argmax of the logits         |

**Faulty UAVs.** A faulty UAV's action has no effect, so its agent-steps (``("agents",
"status")`` False when it acted) are left out of the policy loss and the entropy bonus and of
the advantage's standardisation (MAPPO's "active masks"); the critic learns the value of every
agent-step, a faulty UAV's included (it may be repaired, and a healthy UAV's last step before it
fails bootstraps from it).
"""

from __future__ import annotations

import torch
from tensordict import TensorDictBase
from torch import nn
from torchrl.modules import ProbabilisticActor
from torchrl.modules.value_norm import PopArtValueNorm
from torchrl.objectives.multiagent import IPPOLoss, MAPPOLoss

from ergn_rl.envs.keys import (
    ACTION,
    AGENT_DONE,
    AGENT_TERMINATED,
    STATUS,
    TRAIN_REWARD,
)
from ergn_rl.policies import make_value_net_from_cfg, value_net_primers
from ergn_rl.policies.factory import LOGITS
from ergn_rl.policies.loader import make_greedy_actor
from ergn_rl.training import builders as B
from ergn_rl.training.algorithms.base import Algorithm
from ergn_rl.training.algorithms.critic import STATE_VALUE, make_critic
from ergn_rl.training.checkpoints import Counters

LOG_PROB = ("agents", "action_log_prob")
ADVANTAGE = ("agents", "advantage")
VALUE_TARGET = ("agents", "value_target")
#: a UAV's action has an effect when it is healthy at the start of the step
ACTING = STATUS


def make_actor(logits_net: nn.Module, action_spec) -> ProbabilisticActor:
    """The stochastic policy: ``Categorical(logits)`` per UAV, writing the action and its
    log-probability (``("agents", "action_log_prob")``)."""
    return ProbabilisticActor(logits_net, in_keys={"logits": LOGITS}, out_keys=[ACTION],
                              spec=action_spec, distribution_class=torch.distributions.Categorical,
                              return_log_prob=True, log_prob_key=LOG_PROB)


def make_ppo_loss(name: str, actor, critic, ppo, device):
    """``MAPPOLoss`` / ``IPPOLoss`` wired to the agents' keys, GAE, PopArt (``value_norm``);
    per-element outputs (``reduction="none"``): :meth:`PPO.masked_loss` reduces them."""
    cls = MAPPOLoss if name == "mappo" else IPPOLoss
    norm = PopArtValueNorm(shape=1, device=device) if ppo.value_norm == "popart" else None
    loss = cls(actor, critic, value_norm=norm, clip_epsilon=float(ppo.clip_epsilon),
               entropy_coeff=float(ppo.entropy_coef), critic_coeff=float(ppo.critic_coef),
               loss_critic_type=ppo.loss_critic, clip_value=_optional(ppo.clip_value),
               normalize_advantage=False, reduction="none")
    loss.set_keys(action=ACTION, sample_log_prob=LOG_PROB, value=STATE_VALUE,
                  advantage=ADVANTAGE, value_target=VALUE_TARGET, reward=TRAIN_REWARD,
                  done=AGENT_DONE, terminated=AGENT_TERMINATED)
    loss.make_value_estimator(gamma=float(ppo.gamma), lmbda=float(ppo.lmbda))
    loss.loss_mask_key = None  # the acting mask is applied in PPO.masked_loss
    return loss


def _optional(value) -> float | None:
    return None if value is None else float(value)


def masked_mean(x: torch.Tensor, mask: torch.Tensor) -> torch.Tensor:
    """Mean of ``x`` over the entries where ``mask`` (same number of elements) is True."""
    mask = mask.reshape(x.shape)
    return torch.where(mask, x, torch.zeros_like(x)).sum() / mask.sum().clamp_min(1)


class PPO(Algorithm):
    """On-policy MAPPO / IPPO (see the module's table)."""

    extra_columns = ("loss_objective", "loss_critic", "loss_entropy", "entropy",
                     "explained_variance", "value_mean")
    optim_fields = ("algo.ppo.lr", "algo.ppo.max_grad_norm")

    def __init__(self, cfg, probe, device: torch.device, run_dir) -> None:
        super().__init__(cfg, device, run_dir)
        self.ppo = ppo = cfg.algo.ppo
        self.logits_net = make_value_net_from_cfg(cfg.algo, probe.obs_dim, device)
        self.primers = tuple(value_net_primers(self.logits_net, probe.n_agents))
        action_spec = probe.full_action_spec_unbatched.to(device)
        self.explore_policy = make_actor(self.logits_net, action_spec)
        self.actor = make_greedy_actor(self.logits_net, cfg.algo, action_spec)
        self.critic = make_critic(cfg.algo.name, probe, ppo, device,
                                  state_once=bool(B.speed_of(cfg).fast_kernels))
        self.loss_module = make_ppo_loss(cfg.algo.name, self.explore_policy, self.critic, ppo,
                                         device)
        self.optimizer = torch.optim.Adam(self.loss_module.parameters(), lr=float(ppo.lr),
                                          eps=float(ppo.adam_eps))
        self.postproc = B.make_postproc(cfg.reward, cfg.env)
        self.batch, self.last = None, {}

    @property
    def policy_net(self) -> nn.Module:
        return self.logits_net

    def collect(self, batch: TensorDictBase) -> None:
        """GAE on the batch (``[B, T]``, time last) with the current critic, the advantage
        standardised over the acting agent-steps; keep it as world-steps for :meth:`update`."""
        loss = self.loss_module
        with torch.no_grad():
            loss.value_estimator(batch, params=loss.critic_network_params,
                                 target_params=loss.target_critic_network_params)
        acting = batch.get(ACTING).unsqueeze(-1)
        adv = batch.get(ADVANTAGE)
        mean = masked_mean(adv, acting)
        std = masked_mean((adv - mean).pow(2), acting).sqrt()
        batch.set(ADVANTAGE, (adv - mean) / (std + 1e-5))
        self.value_mean = batch.get(STATE_VALUE).mean().item()
        self.batch = batch.reshape(-1)

    def update(self, counters: Counters) -> None:
        """``epochs`` passes over the batch, each in ``minibatches`` shuffled minibatches."""
        batch, ppo = self.batch, self.ppo
        size = -(-batch.shape[0] // int(ppo.minibatches))
        parts = []
        for _ in range(int(ppo.epochs)):
            order = torch.randperm(batch.shape[0], device=batch.device)
            for start in range(0, batch.shape[0], size):
                sub = batch[order[start:start + size]]
                total, out = self.masked_loss(self.loss_module(sub), sub)
                self.optimizer_step(total, counters, ppo.max_grad_norm)
                parts.append(out)
        self.last = {k: torch.stack([p[k] for p in parts]).mean().item() for k in parts[0]}
        self.batch = None

    def masked_loss(self, out: TensorDictBase, sub: TensorDictBase) -> tuple:
        """``(total loss, its parts detached)``: the policy and entropy terms averaged over
        the acting agent-steps (a faulty UAV's action feeds no gradient), the critic's over
        every agent-step."""
        acting = sub.get(ACTING)
        parts = {"loss_objective": masked_mean(out["loss_objective"], acting),
                 "loss_entropy": masked_mean(out["loss_entropy"], acting),
                 "loss_critic": out["loss_critic"].mean()}
        total = sum(parts.values())
        logged = {**{k: v.detach() for k, v in parts.items()}, "loss": total.detach(),
                  "entropy": out["entropy"].detach().mean()}
        if "explained_variance" in out.keys():
            logged["explained_variance"] = out["explained_variance"].detach().float().mean()
        return total, logged

    def metrics(self) -> dict:
        return {**self.last, "value_mean": getattr(self, "value_mean", float("nan"))}


__all__ = ["PPO", "make_actor", "make_critic", "make_ppo_loss", "masked_mean", "ACTING"]

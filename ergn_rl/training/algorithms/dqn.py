"""DQN with parameters shared by the UAVs (independent Q-learning): the paper's algorithm, for
the four variants ``algo=dqn | dgn | ergn | ergn_lstm``.

| piece            | from                                                                 |
|------------------|----------------------------------------------------------------------|
| ``value_net``      | :func:`ergn_rl.policies.make_value_net_from_cfg` (``algo``)            |
| ``explore_policy`` | ``QValueActor`` + epsilon-greedy (``explore``)                         |
| ``loss_module``    | ``FusedDQNLoss`` (TorchRL's ``DQNLoss``, fused) + target updater (``td``) |
| data path        | n-step transitions in a ``TensorDictReplayBuffer`` (``replay``)        |
| update           | ``loop.updates_per_batch`` sampled steps once the buffer is warm       |
"""

from __future__ import annotations

import logging
from pathlib import Path

import torch
from tensordict import TensorDictBase

from ergn_rl.envs import make_env
from ergn_rl.envs.keys import ACTION, CHOSEN_ACTION_VALUE
from ergn_rl.policies import make_qvalue_actor, make_value_net_from_cfg, value_net_primers
from ergn_rl.training import builders as B
from ergn_rl.training import loop_state as LS
from ergn_rl.training import replay as R
from ergn_rl.training.algorithms.base import Algorithm
from ergn_rl.training.checkpoints import Counters
from ergn_rl.training.exploration import GUIDE_ACTION
from ergn_rl.training.n_step import n_step_returns

log = logging.getLogger("ergn_rl")

class DQN(Algorithm):
    """Off-policy value learning from replay; subclasses change the loss (:meth:`make_loss`)
    and what a stored transition holds (:meth:`transitions`)."""

    #: whether the loss has the large-margin term of ``td.margin_coef`` (``recipe=guide_margin``)
    margin_term = True

    def __init__(self, cfg, probe, device: torch.device, run_dir: Path) -> None:
        super().__init__(cfg, device, run_dir)
        self.value_net = make_value_net_from_cfg(cfg.algo, probe.obs_dim, device)
        self.primers = tuple(value_net_primers(self.value_net, probe.n_agents))
        action_spec = probe.full_action_spec_unbatched.to(device)
        self.actor = make_qvalue_actor(self.value_net, action_spec)
        self.learn_guide = self.margin_term and float(cfg.td.margin_coef) > 0
        self.explore_policy, self.egreedy = B.make_exploration(
            self.actor, action_spec, cfg.explore, device, record_guide=self.learn_guide)
        speed = B.speed_of(cfg)
        self.loss_module, self.target_updater = self.make_loss(probe, bool(speed.fast_kernels))
        self.optimizer = B.make_optimizer(self.loss_module, cfg.optim, speed)
        self.precision = lambda: B.update_precision(speed, device)
        self.postproc = B.make_postproc(cfg.reward, cfg.env)
        self.seq_len = R.sequence_len(cfg.replay, self.value_net)
        if self.seq_len > 1:
            R.use_sequence_training(self.value_net)
        self.burn_in = int(cfg.replay.burn_in) if self.seq_len > 1 else 0
        self.keys = R.transition_keys(self.value_net, sequences=self.seq_len > 1)
        if self.learn_guide:
            self.keys.append(GUIDE_ACTION)
        self.last_loss = self.last_margin = self.q_mean = float("nan")

    @property
    def policy_net(self) -> torch.nn.Module:
        return self.value_net

    @property
    def epsilon(self) -> float:
        return float(self.egreedy.eps)

    def make_loss(self, probe, fast_kernels: bool) -> tuple:
        """``(loss, target updater)``: the fused ``DQNLoss`` of :func:`~.builders.make_loss`."""
        return B.make_loss(self.actor, self.cfg.td, fast_kernels)

    # --- data -----------------------------------------------------------------------------
    def build_data(self, exp) -> None:
        """The replay buffer, sized from one real transition."""
        cfg = self.cfg
        step_bytes = R.bytes_per_step(self._probe_transition(exp.scenario))
        capacity = R.buffer_capacity(cfg.replay, step_bytes, self.run_dir)
        self.buffer = R.make_replay_buffer(cfg.replay, capacity, self.run_dir / "buffer",
                                           self.seq_len, self.burn_in)
        log.info("replay: %d world-steps x %d bytes = %.2f GB", capacity, step_bytes,
                 capacity * step_bytes / 1e9)

    def _probe_transition(self, scenario: dict) -> TensorDictBase:
        """One stored world-step, built as the loop builds them (for the buffer's size)."""
        env = make_env(scenario, 1, self.device, 0, self.primers)
        with torch.no_grad():
            batch = self.postproc(env.rollout(1, self.actor, auto_reset=True))
        env.close()
        if self.learn_guide:  # what the explore policy adds (sized only: no guide call)
            batch.set(GUIDE_ACTION, torch.zeros_like(batch.get(ACTION)))
        if self.seq_len > 1:
            batch.set(R.TRAJ_IDS, torch.zeros(batch.shape, dtype=torch.long))
        return self.transitions(batch)[0, 0]

    def transitions(self, batch: TensorDictBase) -> TensorDictBase:
        """The stored (n-step) transitions of a collector batch ``[B, T]``."""
        td = self.cfg.td
        return n_step_returns(batch.select(*self.keys), int(td.n_step), float(td.gamma))

    def collect(self, batch: TensorDictBase) -> None:
        """Keep the acting-time Q-values' mean; store the batch's transitions."""
        self.q_mean = batch.get(CHOSEN_ACTION_VALUE).mean().item()  # at acting time
        self.buffer.extend(self.transitions(batch).reshape(-1).to("cpu"))

    def save_data(self, ckpt_dir: Path, frames: int) -> dict:
        return {"replay": LS.save_replay(self.buffer, ckpt_dir, frames)}

    def load_data(self, ckpt: dict, ckpt_dir: Path) -> None:
        LS.load_replay(self.buffer, ckpt_dir, ckpt["replay"])
        log.info("exact resume: %d world-steps of replay and the worlds' state restored",
                 len(self.buffer))

    # --- learning -------------------------------------------------------------------------
    def follow_schedules(self, frames: int) -> None:
        """Epsilon for the next batch, from the frame count (resume-safe)."""
        self.egreedy.eps.fill_(B.epsilon_at(frames, self.cfg.explore,
                                            int(self.cfg.loop.init_random_frames)))

    def update(self, counters: Counters) -> None:
        """``loop.updates_per_batch`` steps once the buffer holds ``init_random_frames``
        world-steps (the frame count on a fresh run; an inexact resume refills that much)."""
        cfg = self.cfg
        if len(self.buffer) >= max(cfg.loop.init_random_frames, cfg.replay.batch_size):
            outs = torch.stack([self.gradient_step(counters)
                                for _ in range(int(cfg.loop.updates_per_batch))])
            self.last_loss = outs["loss"].mean().item()
            if self.learn_guide:
                self.last_margin = outs["loss_margin"].mean().item()

    def gradient_step(self, counters: Counters) -> TensorDictBase:
        """One update; returns the loss module's outputs, detached."""
        sample = self.buffer.sample().to(self.device)
        if self.seq_len > 1:  # [n_slices, seq_len]: the LSTM runs along the slices
            sample = sample.reshape(-1, self.burn_in + self.seq_len)
            sample = R.refresh_recurrent_state(self.value_net, sample, self.burn_in)
        with self.precision():
            out = self.loss_module(sample)
        self.optimizer_step(out["loss"], counters, self.cfg.optim.max_grad_norm)
        return out.detach()

    def metrics(self) -> dict:
        row = {"epsilon": self.epsilon, "loss": self.last_loss, "q_mean": self.q_mean}
        if self.learn_guide:
            row["loss_margin"] = self.last_margin
        return row

"""The algorithm part of a training run: what :class:`~ergn_rl.training.experiment.Experiment`
asks of an algorithm (BenchMARL's ``Algorithm`` classes are the model).

The loop (:func:`ergn_rl.training.loop.train`) is the same for every algorithm; an algorithm
supplies the pieces and the steps that differ:

| member                 | what it is                                                          |
|------------------------|---------------------------------------------------------------------|
| ``policy_net``           | the greedy policy's network (the checkpoint's ``value_net``: Q-values |
|                        | or the actor's logits)                                              |
| ``actor``                | the greedy actor (final evaluation)                                 |
| ``explore_policy``       | the collection policy (epsilon-greedy, or the stochastic actor)     |
| ``loss_module``          | a TorchRL loss (``DQNLoss``, ``QMixerLoss``, ``MAPPOLoss``...)        |
| ``optimizer``            | Adam over the loss's parameters                                      |
| ``target_updater``       | ``SoftUpdate`` / ``HardUpdate``, or ``None``                          |
| ``postproc``             | the collector's postproc (per-agent done flags, training reward)    |
| ``primers``              | the env primers the policy needs (LSTM states)                      |
| ``build_data(exp)``      | the data path: a replay buffer, or nothing (on-policy)              |
| ``collect(batch)``       | take one collector batch (store transitions, or keep the batch)     |
| ``update(counters)``     | the gradient steps for this batch                                   |
| ``follow_schedules(f)``  | schedules set from the frame count (epsilon)                        |
| ``metrics()``            | the algorithm's columns of ``metrics.csv``                            |
| ``save_data``            | exact resume: the data that outlives a batch (the replay buffer)    |
| ``load_data``            | puts it back                                                        |
"""

from __future__ import annotations

from pathlib import Path

import torch
from omegaconf import DictConfig
from tensordict import TensorDictBase

from ergn_rl.training.checkpoints import Counters


class NonFiniteLossError(FloatingPointError):
    """The loss became NaN or infinite; the last good checkpoint is kept."""


class Algorithm:
    """Base of the algorithm parts (see the module's table); the defaults suit an algorithm
    without replay, target network or schedules."""

    #: ``metrics.csv`` columns beyond :data:`~ergn_rl.training.progress.COLUMNS`
    extra_columns: tuple[str, ...] = ()
    target_updater = None
    #: an exploration epsilon to record in checkpoints (NaN: none)
    epsilon = float("nan")

    def __init__(self, cfg: DictConfig, device: torch.device, run_dir: Path) -> None:
        self.cfg, self.device, self.run_dir = cfg, device, Path(run_dir)

    # --- data -----------------------------------------------------------------------------
    def build_data(self, exp) -> None:
        """Build the data path (called before the collector is built)."""

    def collect(self, batch: TensorDictBase) -> None:
        raise NotImplementedError

    def save_data(self, ckpt_dir: Path, frames: int) -> dict:
        """Checkpoint entries for an exact resume (beyond the loop's state)."""
        return {}

    def load_data(self, ckpt: dict, ckpt_dir: Path) -> None:
        """Put back what :meth:`save_data` saved."""

    # --- learning -------------------------------------------------------------------------
    def update(self, counters: Counters) -> None:
        raise NotImplementedError

    def follow_schedules(self, frames: int) -> None:
        """Schedules that depend on the frame count alone (resume-safe)."""

    def metrics(self) -> dict:
        return {}

    #: the config fields of the learning rate and the gradient clipping (for error messages)
    optim_fields = ("optim.lr", "optim.max_grad_norm")

    def optimizer_step(self, loss: torch.Tensor, counters: Counters,
                       max_grad_norm: float | None) -> None:
        """Check ``loss``, backpropagate, clip, step the optimizer (and the target network)."""
        if not torch.isfinite(loss):
            raise NonFiniteLossError(
                f"loss became {loss.item()} at {counters.frames} frames (update "
                f"{counters.updates}); last good checkpoint kept in "
                f"{self.run_dir / 'checkpoints'}. Lower {self.optim_fields[0]} or set "
                f"{self.optim_fields[1]}.")
        self.optimizer.zero_grad(set_to_none=True)
        loss.backward()
        if max_grad_norm is not None:
            torch.nn.utils.clip_grad_norm_(self.loss_module.parameters(), float(max_grad_norm))
        self.optimizer.step()
        if self.target_updater is not None:
            self.target_updater.step()
        counters.updates += 1

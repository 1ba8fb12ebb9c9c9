"""The training algorithms, one small file each, behind one interface
(:class:`~ergn_rl.training.algorithms.base.Algorithm`); ``algo.name`` picks one.

| ``algo.name``                 | algorithm (file)                                | data path |
|-----------------------------|-------------------------------------------------|-----------|
| dqn, dgn, ergn, ergn_lstm   | DQN / IQL, shared parameters (``dqn.py``)         | replay    |
| qmix, vdn                   | ``QMixerLoss``, ``QMixer`` / ``VDNMixer`` (``qmix.py``) | replay |
| mappo, ippo                 | ``MAPPOLoss`` / ``IPPOLoss``, GAE (``ppo.py``)        | on-policy |

The network body of ``qmix``, ``vdn``, ``mappo`` and ``ippo`` is ``algo.body`` (``mlp``, ``dgn``,
``ergn``, ``ergn_lstm``); the value-based variants are their own body.
"""

from __future__ import annotations

from pathlib import Path

import torch
from omegaconf import DictConfig

from ergn_rl.policies.factory import POLICY_GRADIENT, VALUE_DECOMPOSITION
from ergn_rl.training.algorithms.base import Algorithm, NonFiniteLossError
from ergn_rl.training.algorithms.dqn import DQN
from ergn_rl.training.algorithms.ppo import PPO
from ergn_rl.training.algorithms.qmix import QMix


def make_algorithm(cfg: DictConfig, probe, device: torch.device, run_dir: Path) -> Algorithm:
    """The algorithm part for ``cfg.algo.name`` (``probe``: a one-world env of the scenario)."""
    name = cfg.algo.name
    if name in VALUE_DECOMPOSITION:
        return QMix(cfg, probe, device, run_dir)
    if name in POLICY_GRADIENT:
        return PPO(cfg, probe, device, run_dir)
    return DQN(cfg, probe, device, run_dir)


__all__ = ["Algorithm", "DQN", "NonFiniteLossError", "PPO", "QMix", "make_algorithm"]

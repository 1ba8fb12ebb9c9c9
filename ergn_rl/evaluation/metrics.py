"""Evaluation metrics as functions of a rollout's trajectory (:func:`.rollout.rollout`)."""

from __future__ import annotations

from dataclasses import dataclass, field

import torch
from tensordict import TensorDict

from ergn_rl.envs import make_env
from ergn_rl.evaluation.rollout import rollout
from ergn_rl.evaluation.stats import mean_ci
from ergn_rl.policies.noise import with_action_noise


@dataclass
class EvalResult:
    """Per-episode outcomes of :func:`evaluate_policy`.

    | field           | shape           | meaning                                           |
    |-----------------|-----------------|---------------------------------------------------|
    | coverage_curve  | [E, T + 1]      | explored cells after each step (column 0: reset)  |
    | repaired        | [E]             | repair events in the episode                      |
    | faults          | [E]             | fault events in the episode                       |
    | episode_return  | [E]             | mean per-UAV return until the episode ended       |
    | full_step       | [E]             | first step with every cell explored (-1: never)   |
    | healthy_curve   | [E, T + 1]      | healthy UAVs after each step (column 0: reset)    |
    | breakdowns      | [E] or None     | breakdown events (``env.fault_rate`` on; they are |
    |                 |                 | in ``faults`` too: battery faults = the rest)     |
    | lost            | [E] or None     | UAVs lost in the episode (``env.loss_prob`` on)   |
    """

    coverage_curve: torch.Tensor
    repaired: torch.Tensor
    faults: torch.Tensor
    episode_return: torch.Tensor
    full_step: torch.Tensor
    healthy_curve: torch.Tensor
    cells: int
    frames: list = field(default_factory=list)
    breakdowns: torch.Tensor | None = None
    lost: torch.Tensor | None = None

    @classmethod
    def from_trajectory(cls, traj: TensorDict, cells: int, frames: list = ()) -> EvalResult:
        coverage = traj.get("coverage")
        full = coverage >= cells
        never = torch.full_like(full[:, 0], -1, dtype=torch.long)
        optional = {k: traj.get(k)[:, -1] for k in ("breakdowns", "lost") if k in traj.keys()}
        return cls(coverage_curve=coverage, repaired=traj.get("repaired")[:, -1],
                   faults=traj.get("faults")[:, -1],
                   episode_return=traj.get("episode_return")[:, -1],
                   full_step=torch.where(full.any(1), full.long().argmax(1), never),
                   healthy_curve=traj.get("status").sum(-1), cells=cells, frames=list(frames),
                   **optional)

    def coverage_at(self, step: int) -> torch.Tensor:
        return self.coverage_curve[:, min(step, self.coverage_curve.shape[1] - 1)].float()

    def fault_metrics(self) -> dict:
        """Per-episode counts of the env's fault processes, when they were on:
        ``breakdowns``, ``battery_faults`` (``faults - breakdowns``) and ``lost``."""
        out = {}
        if self.breakdowns is not None:
            out["breakdowns"] = self.breakdowns.float()
            out["battery_faults"] = (self.faults - self.breakdowns).float()
        if self.lost is not None:
            out["lost"] = self.lost.float()
        return out

    def summary(self) -> dict:
        """Flat dict of mean / std / ci95 for each metric (JSON-friendly)."""
        out = {"episodes": int(self.repaired.numel()), "cells": self.cells}
        last = self.coverage_curve.shape[1] - 1
        reached = self.full_step[self.full_step >= 0].float()
        h = self.healthy_curve.float()
        metrics = {"coverage_final": self.coverage_at(last), "coverage_100": self.coverage_at(100),
                   "repaired": self.repaired.float(), "faults": self.faults.float(),
                   "episode_return": self.episode_return.float(), "full_step": reached,
                   "healthy_final": h[:, last], "healthy_100": h[:, min(100, last)]}
        metrics.update(self.fault_metrics())
        for name, values in metrics.items():
            for stat, v in mean_ci(values.tolist()).items():
                if stat != "n":
                    out[f"{name}_{stat}"] = v
        out["full_fraction"] = float(reached.numel()) / max(self.full_step.numel(), 1)
        return out


def evaluate_policy(policy, scenario: dict, episodes: int = 100, seed: int = 0,
                    device="cpu", primers: tuple = (), gif_world: int | None = None,
                    gif_every: int = 1, max_steps: int | None = None,
                    act_epsilon: float = 0.0) -> EvalResult:
    """Roll ``policy`` out greedily for ``episodes`` episodes of ``scenario`` (env fields),
    all in one vectorised env of ``batch_size=[episodes]`` (see :func:`.rollout.rollout`).
    ``act_epsilon``: each UAV's action replaced by a random one with that probability, its
    noise seeded from ``seed`` (:func:`ergn_rl.policies.noise.with_action_noise`)."""
    env = make_env(scenario, episodes, device, seed, primers)
    policy = with_action_noise(policy, act_epsilon, seed)
    traj, frames = rollout(policy, env, max_steps, gif_world, gif_every)
    cells = env.base_env.size ** 2
    env.close()
    return EvalResult.from_trajectory(traj, cells, frames)

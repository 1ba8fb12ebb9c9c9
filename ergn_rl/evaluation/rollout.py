"""Run a policy greedily on a batch of worlds (one world per episode, all stepped at once)."""

from __future__ import annotations

from dataclasses import dataclass, field

import torch
from torchrl.envs.utils import ExplorationType, set_exploration_type, step_mdp

from ergn_rl.evaluation.stats import mean_ci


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
    """

    coverage_curve: torch.Tensor
    repaired: torch.Tensor
    faults: torch.Tensor
    episode_return: torch.Tensor
    full_step: torch.Tensor
    healthy_curve: torch.Tensor
    cells: int
    frames: list = field(default_factory=list)

    def coverage_at(self, step: int) -> torch.Tensor:
        return self.coverage_curve[:, min(step, self.coverage_curve.shape[1] - 1)].float()

    def summary(self) -> dict:
        """Flat dict of mean / std / ci95 for each metric (JSON-friendly)."""
        out = {"episodes": int(self.repaired.numel()), "cells": self.cells}
        last = self.coverage_curve.shape[1] - 1
        reached = self.full_step[self.full_step >= 0].float()
        metrics = {"coverage_final": self.coverage_at(last), "coverage_100": self.coverage_at(100),
                   "repaired": self.repaired.float(), "faults": self.faults.float(),
                   "episode_return": self.episode_return.float(), "full_step": reached}
        h = self.healthy_curve.float()
        metrics.update(healthy_final=h[:, last], healthy_100=h[:, min(100, last)])
        for name, values in metrics.items():
            for stat, v in mean_ci(values.tolist()).items():
                if stat != "n":
                    out[f"{name}_{stat}"] = v
        out["full_fraction"] = float(reached.numel()) / max(self.full_step.numel(), 1)
        return out


@torch.no_grad()
def evaluate_policy(policy, scenario: dict, episodes: int = 100, seed: int = 0,
                    device="cpu", primers: tuple = (), gif_world: int | None = None,
                    gif_every: int = 1, max_steps: int | None = None) -> EvalResult:
    """Roll ``policy`` out greedily for ``episodes`` episodes of ``scenario`` (env fields).

    All episodes run in one vectorised env of ``batch_size=[episodes]``; worlds that finish
    early (full coverage) keep their final coverage. ``gif_world`` records RGB frames of that
    world into ``result.frames`` (every ``gif_every``-th step, and always its last one).
    """
    from ergn_rl.training.builders import EPISODE_RETURN_KEY, make_env

    env = make_env(scenario, episodes, device, seed, primers)
    steps = int(max_steps or env.base_env.config.max_steps)
    td = env.reset()
    curve = [td.get("coverage").squeeze(-1)]
    healthy = [td.get(("agents", "status")).sum(-1)]
    finished = torch.zeros(episodes, dtype=torch.bool, device=td.device)
    ret = torch.zeros(episodes, device=td.device)
    repaired = torch.zeros(episodes, dtype=torch.long, device=td.device)
    faults = torch.zeros_like(repaired)
    frames = [env.base_env.render(world=gif_world)] if gif_world is not None else []
    with set_exploration_type(ExplorationType.DETERMINISTIC):
        for t in range(1, steps + 1):
            td = env.step(policy(td))
            nxt = td.get("next")
            active = ~finished
            ret = torch.where(active, nxt.get(EPISODE_RETURN_KEY).mean((-2, -1)), ret)
            repaired = torch.where(active, nxt.get("repaired").squeeze(-1), repaired)
            faults = torch.where(active, nxt.get("faults").squeeze(-1), faults)
            curve.append(torch.where(active, nxt.get("coverage").squeeze(-1), curve[-1]))
            healthy.append(torch.where(active, nxt.get(("agents", "status")).sum(-1), healthy[-1]))
            finished |= nxt.get("done").squeeze(-1)
            if gif_world is not None and bool(active[gif_world]) and (
                    t % gif_every == 0 or t == steps or bool(finished[gif_world])):
                frames.append(env.base_env.render(world=gif_world))
            td = step_mdp(td)
            if bool(finished.all()):
                break
    cells = env.base_env.size ** 2
    curve_t, healthy_t = (_pad(torch.stack(c, dim=1).cpu(), steps + 1) for c in (curve, healthy))
    full = curve_t >= cells
    full_step = torch.where(full.any(1), full.float().argmax(1), torch.full_like(full[:, 0], -1,
                                                                               dtype=torch.long))
    result = EvalResult(coverage_curve=curve_t, repaired=repaired.cpu(),
                        faults=faults.cpu(), episode_return=ret.cpu(),
                        full_step=full_step.long(), cells=cells, healthy_curve=healthy_t,
                        frames=frames)
    env.close()
    return result


def _pad(curve: torch.Tensor, length: int) -> torch.Tensor:
    """Extend ``[E, T']`` to ``[E, length]`` with its last column (every world ended early)."""
    if curve.shape[1] >= length:
        return curve
    return torch.cat([curve, curve[:, -1:].expand(-1, length - curve.shape[1])], dim=1)

"""One greedy rollout over a batch of worlds (one world per episode, all stepped at once), and
the stacked trajectory it returns. Evaluation, checkpoint selection and the fault diagnostics
all read this one trajectory; their metrics are functions of it (:mod:`.metrics`, :mod:`.faults`).

| ``Trajectory`` key | shape             | meaning (column 0: after the reset)                   |
|------------------|-------------------|-------------------------------------------------------|
| ``coverage``       | [E, T + 1] long   | explored cells after each step                        |
| ``repaired``       | [E, T + 1] long   | repair events so far                                  |
| ``faults``         | [E, T + 1] long   | fault events so far                                   |
| ``episode_return`` | [E, T + 1] float  | mean per-UAV return so far                            |
| ``status``         | [E, T + 1, N] bool | healthy after each step                              |
| ``position``       | [E, T + 1, N, 2]  | (x, y) after each step                                |
| ``breakdowns``     | [E, T + 1] long   | breakdown events so far (only with ``env.fault_rate``) |
| ``lost``           | [E, T + 1] long   | lost UAVs so far (only with ``env.loss_prob``)         |
| ``keys``' names    | [E, T + 1, ...]   | any other emitted entry asked for, under its last name |

A world whose episode ended (its map full) keeps its final values for the remaining columns;
the rollout stops early once every world has ended, and pads the rest the same way.
"""

from __future__ import annotations

import torch
from tensordict import TensorDict
from torchrl.envs.utils import ExplorationType, set_exploration_type, step_mdp

from ergn_rl.envs.keys import EPISODE_RETURN, POSITION, STATUS

_WORLD_KEYS = ("coverage", "repaired", "faults")
_FAULT_KEYS = ("breakdowns", "lost")  # emitted only when the env's fault process is on


def _snapshot(td, episode_return: torch.Tensor, keys: tuple = ()) -> dict:
    out = {k: td.get(k).squeeze(-1) for k in _WORLD_KEYS}
    out.update({k: td.get(k).squeeze(-1) for k in _FAULT_KEYS if k in td.keys()})
    out.update(episode_return=episode_return, status=td.get(STATUS), position=td.get(POSITION))
    out.update({_name(k): td.get(k) for k in keys})
    return out


def _name(key) -> str:
    """A tensordict key's last name (``("agents", "adjacency")`` -> ``"adjacency"``)."""
    return key if isinstance(key, str) else key[-1]


@torch.no_grad()
def rollout(policy, env, steps: int | None = None, gif_world: int | None = None,
            gif_every: int = 1, keys: tuple = ()) -> tuple[TensorDict, list]:
    """Run ``policy`` greedily in ``env`` (a batched env from :func:`ergn_rl.envs.make_env`)
    for ``steps`` steps (default: the episode length); returns ``(trajectory, frames)``.

    ``gif_world`` records RGB frames of that world (every ``gif_every``-th step, and always its
    last one) into ``frames``. ``keys``: more emitted entries to record (e.g.
    ``("agents", "adjacency")``), each under its last name.
    """
    steps = int(steps or env.base_env.config.max_steps)
    td = env.reset()
    worlds = td.batch_size[0]
    columns = [_snapshot(td, torch.zeros(worlds, device=td.device), keys)]
    finished = torch.zeros(worlds, dtype=torch.bool, device=td.device)
    frames = [env.base_env.render(world=gif_world)] if gif_world is not None else []
    with set_exploration_type(ExplorationType.DETERMINISTIC):
        for t in range(1, steps + 1):
            td = env.step(policy(td))
            nxt = td.get("next")
            now = _snapshot(nxt, nxt.get(EPISODE_RETURN).mean((-2, -1)), keys)
            columns.append({k: _hold(finished, v, columns[-1][k]) for k, v in now.items()})
            was_active = ~finished
            finished = finished | nxt.get("done").squeeze(-1)
            if gif_world is not None and bool(was_active[gif_world]) and (
                    t % gif_every == 0 or t == steps or bool(finished[gif_world])):
                frames.append(env.base_env.render(world=gif_world))
            td = step_mdp(td)
            if bool(finished.all()):
                break
    columns += [columns[-1]] * (steps + 1 - len(columns))
    traj = TensorDict({k: torch.stack([c[k] for c in columns], 1).cpu() for k in columns[0]},
                      batch_size=[worlds, steps + 1])
    return traj, frames


def _hold(finished: torch.Tensor, new: torch.Tensor, old: torch.Tensor) -> torch.Tensor:
    """``new`` for the worlds still running, ``old`` for the finished ones."""
    mask = finished.view(-1, *([1] * (new.dim() - 1)))
    return torch.where(mask, old, new)

"""Where a policy loses its UAVs: faults, how long they wait for a rescue, and how far help was.

    python scripts/fault_diagnostic.py RUN/checkpoints/best.pt [--episodes 40 --seed 777]
    python scripts/fault_diagnostic.py frontier              # a scripted policy (paper scenario)

Rolls the policy out greedily (one world per episode, all stepped at once) and prints, over the
*visible* faults (a UAV healthy at step t-1 and faulty at t; a UAV that runs dry next to a partner
is repaired in the same step and never shows as faulty):

| line              | meaning                                                              |
|-------------------|----------------------------------------------------------------------|
| visible faults    | per episode                                                          |
| never repaired    | per episode: visible faults still faulty at the last step            |
| wait              | steps from a visible fault to its repair (the repaired ones)         |
| nearest healthy   | distance from the faulty UAV to the nearest healthy one at the fault |
| healthy at t      | healthy UAVs at a few steps, mean over episodes                      |
"""

from __future__ import annotations

import argparse
from pathlib import Path

import torch
from torchrl.envs.utils import ExplorationType, set_exploration_type, step_mdp

from ergn_rl.policies.scripted import SCRIPTED
from ergn_rl.training import builders as B

CONF = Path(__file__).resolve().parents[1] / "conf"
BINS = (0.0, 1.0, 4.0, 8.0, 15.0, float("inf"))


def load(policy: str, episodes: int, seed: int):
    """``(policy, env)`` for a checkpoint path or a scripted policy's name, loaded as
    ``ergn_rl.evaluate`` loads them (its config, its :func:`~ergn_rl.evaluate.load_policy`)."""
    from hydra import compose, initialize_config_dir

    from ergn_rl.evaluate import load_policy

    overrides = [f"algo={policy}"] if policy in SCRIPTED else [f"checkpoint={policy}"]
    with initialize_config_dir(str(CONF), version_base="1.3"):
        cfg = compose("evaluate", overrides=overrides)
    net, scenario, primers, _ = load_policy(cfg, overrides, "cpu")
    return net, B.make_env(scenario, episodes, "cpu", seed, primers)


@torch.no_grad()
def rollout(policy, env) -> tuple[torch.Tensor, torch.Tensor]:
    """``positions [E, T+1, N, 2]`` (float) and ``status [E, T+1, N]`` (bool), reset included."""
    td = env.reset()
    pos, status = [], []
    with set_exploration_type(ExplorationType.DETERMINISTIC):
        for _ in range(env.base_env.config.max_steps):
            pos.append(td.get(("agents", "position")).float())
            status.append(td.get(("agents", "status")))
            td = step_mdp(env.step(policy(td)))
    pos.append(td.get(("agents", "position")).float())
    status.append(td.get(("agents", "status")))
    return torch.stack(pos, 1), torch.stack(status, 1)


def fault_stats(pos: torch.Tensor, status: torch.Tensor) -> dict:
    episodes, steps, n = status.shape
    fault = status[:, :-1] & ~status[:, 1:]  # [E, T, N]: visible fault at step t+1
    # first healthy step at or after each step (steps if never), by a backward scan over time
    nxt = torch.full((episodes, steps, n), steps)
    for t in range(steps - 1, -1, -1):
        later = nxt[:, t + 1] if t + 1 < steps else torch.full((episodes, n), steps)
        nxt[:, t] = torch.where(status[:, t], t, later)
    after = torch.cat([nxt[:, 2:], torch.full((episodes, 1, n), steps)], 1)  # from step t+2
    repaired = fault & (after < steps)
    wait = (after - torch.arange(1, steps).view(1, -1, 1))[repaired].float()
    dist = (pos[:, 1:, :, None] - pos[:, 1:, None, :]).norm(dim=-1)  # [E, T, N, N]
    helper = status[:, 1:, None, :] & ~torch.eye(n, dtype=torch.bool)
    nearest = torch.where(helper, dist, torch.inf).min(-1).values[fault]
    return {"visible faults": fault.sum().item() / episodes,
            "never repaired": (fault & ~repaired).sum().item() / episodes,
            "wait": wait, "nearest": nearest, "healthy": status.float().sum(-1).mean(0)}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("policy", help="a checkpoint path, or random | frontier")
    parser.add_argument("--episodes", type=int, default=40)
    parser.add_argument("--seed", type=int, default=777)
    args = parser.parse_args()
    torch.manual_seed(args.seed)
    stats = fault_stats(*rollout(*load(args.policy, args.episodes, args.seed)))
    wait, nearest, healthy = stats["wait"], stats["nearest"], stats["healthy"]
    print(f"{args.policy}: {args.episodes} episodes, seed {args.seed}")
    print(f"visible faults per episode {stats['visible faults']:.1f}, never repaired "
          f"{stats['never repaired']:.1f}; wait for a repair: median {wait.median():.0f}, "
          f"mean {wait.mean():.1f} steps")
    for lo, hi in zip(BINS[:-1], BINS[1:]):
        above = nearest > lo if lo else nearest >= lo
        share = (above & (nearest <= hi)).float().mean()
        print(f"  nearest healthy UAV at the fault in ({lo:g}, {hi:g}]: {share:.2f}")
    print("healthy at steps 20, 40, 100, 200:",
          ", ".join(f"{healthy[min(t, len(healthy) - 1)]:.1f}" for t in (20, 40, 100, 200)))


if __name__ == "__main__":
    main()

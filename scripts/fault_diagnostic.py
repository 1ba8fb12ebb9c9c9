"""Where a policy loses its UAVs: faults, how long they wait for a rescue, and how far help was.

    python scripts/fault_diagnostic.py RUN/checkpoints/best.pt [--episodes 40 --seed 777]
    python scripts/fault_diagnostic.py frontier              # a scripted policy (paper scenario)

Rolls the policy out greedily with :func:`ergn_rl.evaluation.rollout` (the evaluation's own
rollout) and prints :func:`ergn_rl.evaluation.fault_stats` of its trajectory.
"""

from __future__ import annotations

import argparse

import torch

from ergn_rl import load_policy
from ergn_rl.config import compose_config
from ergn_rl.envs import make_env, scenario_fields
from ergn_rl.evaluation import fault_stats, rollout
from ergn_rl.policies.scripted import SCRIPTED, make_scripted_policy

BINS = (0.0, 1.0, 4.0, 8.0, 15.0, float("inf"))


def load(policy: str, episodes: int, seed: int, **env_overrides):
    """``(policy, env)`` for a checkpoint path (its scenario) or a scripted policy's name (the
    paper scenario), with ``env_overrides`` (scenario fields, e.g. ``uavs=20``) replacing
    fields of it."""
    if policy not in SCRIPTED:
        return load_policy(policy, [episodes], seed, **env_overrides)
    scenario = {**scenario_fields(compose_config([], "evaluate").env), **env_overrides}
    env = make_env(scenario, episodes, "cpu", seed)
    return make_scripted_policy(policy, env.base_env), env


def policy_args(doc: str, episodes: int, seed: int) -> argparse.Namespace:
    """The diagnostic scripts' arguments: a policy (checkpoint or scripted name), episodes,
    seed; torch is seeded with it."""
    parser = argparse.ArgumentParser(description=doc.splitlines()[0])
    parser.add_argument("policy", help="a checkpoint path, or " + " | ".join(SCRIPTED))
    parser.add_argument("--episodes", type=int, default=episodes)
    parser.add_argument("--seed", type=int, default=seed)
    args = parser.parse_args()
    torch.manual_seed(args.seed)
    return args


def main() -> None:
    args = policy_args(__doc__, episodes=40, seed=777)
    traj, _ = rollout(*load(args.policy, args.episodes, args.seed))
    stats = fault_stats(traj.get("position"), traj.get("status"))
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

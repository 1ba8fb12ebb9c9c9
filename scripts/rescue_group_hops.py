"""How many communication hops ERGN's rescue groups span (what a decentralised UAV must hear).

    python scripts/rescue_group_hops.py docs/results/sixth_report/runs/2_ergn_s0/policy.pt \
        --episodes 100
    python scripts/rescue_group_hops.py frontier --episodes 100      # a scripted policy

Rolls the policy out greedily with :func:`ergn_rl.evaluation.rollout` (the paper scenario for a
scripted policy, the trained one for a checkpoint), takes every step's communication graph
as the environment emitted it (``distance <= comm_range``, faulty UAVs included; lost UAVs and
dropped links out when those fault processes are on), builds the rescue groups from it and the
statuses (:func:`ergn_rl.modules.rescue_components`), then prints, over all steps of all
episodes:

- the hop *diameter* of each rescue group (the largest hop distance between two members), and
- each member's *eccentricity* (the largest hop distance from it to a member of its group: how far
  its ERGN mask row reaches),

with hops counted on the whole communication graph (any UAV relays) and, in brackets, on links
inside the group only. All of it is batched tensor work over ``episodes x steps`` graphs.
"""

from __future__ import annotations

import torch
from fault_diagnostic import load, policy_args  # the sibling script (scripts/ is on sys.path)

from ergn_rl.envs.keys import ADJACENCY
from ergn_rl.evaluation import rollout
from ergn_rl.modules import rescue_components

UNREACHED = 1 << 20


def adjacency_from(position: torch.Tensor, comm_d2: int) -> torch.Tensor:
    """``[*B, N, 2]`` int positions -> bool ``[*B, N, N]`` links (``d^2 <= comm_d2``, no self)."""
    d = position.unsqueeze(-2) - position.unsqueeze(-3)
    n = position.shape[-2]
    return ((d * d).sum(-1) <= comm_d2) & ~torch.eye(n, dtype=torch.bool)


def hop_distances(adjacency: torch.Tensor) -> torch.Tensor:
    """All-pairs hop counts ``[*B, N, N]`` int64 by breadth-first frontier expansion, batched
    (``UNREACHED`` where no path)."""
    n = adjacency.shape[-1]
    reach = torch.eye(n, dtype=torch.bool).expand_as(adjacency).clone()
    dist = torch.where(reach, 0, UNREACHED)
    step = adjacency.to(torch.float32)
    for hops in range(1, n):
        new = reach | (torch.matmul(reach.to(torch.float32), step) > 0)
        dist = torch.where(new & ~reach, hops, dist)
        if torch.equal(new, reach):
            break
        reach = new
    return dist


def group_hops(adjacency: torch.Tensor, status: torch.Tensor) -> dict:
    """Rescue groups of ``[M, N, N]`` graphs: per member its eccentricity, per group its diameter,
    size and faulty count; ``"*_inside"``: the same with hops over in-group links only."""
    in_group, label = rescue_components(adjacency, status)
    same = in_group.unsqueeze(-1) & in_group.unsqueeze(-2) & (label.unsqueeze(-1)
                                                             == label.unsqueeze(-2))
    head = in_group & (label == torch.arange(label.shape[-1]))  # one member per group
    out = {"size": same.sum(-1)[head], "faulty": ((~status).unsqueeze(-2) & same).sum(-1)[head],
           "member_share": in_group.float().mean()}
    for suffix, links in (("", adjacency), ("_inside", adjacency & same)):
        dist = hop_distances(links)
        ecc = torch.where(same, dist, -1).amax(-1)  # [M, N]; -1 outside any group
        diam = torch.where(same, ecc.unsqueeze(-2), -1).amax(-1)  # each member: its group's
        out[f"eccentricity{suffix}"] = ecc[in_group]
        out[f"diameter{suffix}"] = diam[head]
    return out


def histogram(values: torch.Tensor, inside: torch.Tensor) -> str:
    """``hops: count (share) [share with in-group links only]`` for every hop count seen."""
    total = max(values.numel(), 1)
    top = int(torch.cat([values, inside]).max()) if values.numel() else -1
    return ", ".join(f"{v}: {int((values == v).sum())} ({(values == v).sum() / total:.2%}) "
                     f"[{(inside == v).sum() / total:.2%}]" for v in range(top + 1))


def live_columns(coverage: torch.Tensor, cells: int) -> torch.Tensor:
    """``[E, T + 1]`` bool: the columns after a step of a running episode (not the reset column,
    not the held copies after a full map)."""
    live = torch.ones_like(coverage, dtype=torch.bool)
    live[:, 0] = False
    live[:, 1:] &= coverage[:, :-1] < cells
    return live


def rollout_graphs(policy, env) -> tuple[torch.Tensor, torch.Tensor]:
    """``(adjacency [M, N, N], status [M, N])`` of the M live steps of a greedy rollout: the
    adjacency the env emitted, which the networks' masks use (in range, faulty UAVs included;
    without lost UAVs and dropped links when ``loss_prob`` / ``link_drop`` are on)."""
    traj, _ = rollout(policy, env, keys=(ADJACENCY,))
    live = live_columns(traj.get("coverage"), env.base_env.config.size ** 2)
    return traj.get("adjacency")[live], traj.get("status")[live]


def live_graphs(doc: str):
    """The diagnostics' common start: parse the arguments, roll the policy out greedily and
    return ``(args, scenario, adjacency [M, N, N], status [M, N])`` over the M live steps."""
    args = policy_args(doc, episodes=100, seed=0)
    policy, env = load(args.policy, args.episodes, args.seed)
    return (args, env.base_env.config, *rollout_graphs(policy, env))


def main() -> None:
    args, cfg, adjacency, status = live_graphs(__doc__)
    steps = adjacency.shape[0]
    stats = group_hops(adjacency, status)
    print(f"{args.policy}: {args.episodes} episodes, seed {args.seed}, L={cfg.size} "
          f"N={cfg.uavs} comm_range={cfg.comm_range:g}, {steps} steps")
    print(f"UAV-steps in a rescue group: {stats['member_share']:.1%}; rescue groups: "
          f"{stats['size'].numel()} ({stats['size'].numel() / steps:.2f} per step)")
    print(f"group size: mean {stats['size'].float().mean():.2f}, max {int(stats['size'].max())}; "
          f"groups merged from several faulty UAVs: {(stats['faulty'] > 1).float().mean():.1%}")
    print("group hop diameter, groups: " + histogram(stats["diameter"], stats["diameter_inside"]))
    print("member eccentricity, member-steps: "
          + histogram(stats["eccentricity"], stats["eccentricity_inside"]))


if __name__ == "__main__":
    main()

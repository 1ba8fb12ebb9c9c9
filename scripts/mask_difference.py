"""How often ERGN's rescue-group mask differs from DGN's plain adjacency mask, on a policy's own
episodes (what the mask can change at all).

    python scripts/mask_difference.py docs/results/runs/p7_ergn_default_s0/policy.pt
    python scripts/mask_difference.py frontier --episodes 100      # a scripted policy

Rolls the policy out greedily (the paper scenario for a scripted policy, the trained one for a
checkpoint), takes every live step's communication graph as the env emitted it (the adjacency
the networks mask with: lost UAVs and dropped links out where those faults are on), and
compares, row by row, :func:`ergn_rl.modules.rescue_mask` with :func:`ergn_rl.modules.plain_mask`
(batched over all steps of all episodes). A row differs where a rescue group adds members that
are not in communication range (a merged group) or drops in-range UAVs that are not in it.
"""

from __future__ import annotations

from rescue_group_hops import live_graphs  # sibling (scripts/ is on sys.path)

from ergn_rl.modules import plain_mask, rescue_mask


def mask_difference(adjacency, status) -> dict:
    """``[M, N, N]`` bool graphs and ``[M, N]`` statuses -> shares of differing rows and links."""
    ergn, dgn = rescue_mask(adjacency, status), plain_mask(adjacency)
    added, dropped = ergn & ~dgn, dgn & ~ergn
    differs = (added | dropped).any(-1)  # [M, N]
    return {"rows": differs.float().mean(), "steps": differs.any(-1).float().mean(),
            "rows_healthy": differs[status].float().mean(),
            "rows_faulty": differs[~status].float().mean() if (~status).any() else float("nan"),
            "added": added.sum(-1)[differs].float().mean(),
            "dropped": dropped.sum(-1)[differs].float().mean(),
            "links": dgn.sum(-1).float().mean(), "links_ergn": ergn.sum(-1).float().mean()}


def main() -> None:
    args, _, adjacency, status = live_graphs(__doc__)
    s = mask_difference(adjacency, status)
    print(f"{args.policy}: {args.episodes} episodes, seed {args.seed}, {adjacency.shape[0]} steps")
    print(f"mask rows that differ from DGN's: {s['rows']:.1%} of UAV-steps (healthy UAVs "
          f"{s['rows_healthy']:.1%}, faulty {s['rows_faulty']:.1%}); steps with any: "
          f"{s['steps']:.1%}")
    print(f"in a differing row: {s['added']:.2f} links added, {s['dropped']:.2f} dropped; "
          f"row size DGN {s['links']:.2f}, ERGN {s['links_ergn']:.2f} (self included)")


if __name__ == "__main__":
    main()

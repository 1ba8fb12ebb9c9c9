"""Where a policy loses its UAVs, from a rollout's trajectory: visible faults, how long they
wait for a rescue, and how far help was (``scripts/fault_diagnostic.py`` prints them).

A *visible* fault is a UAV healthy after step t-1 and faulty after t (a UAV that runs dry next
to a partner is repaired in the same step and never shows as faulty).

| key              | meaning                                                              |
|------------------|----------------------------------------------------------------------|
| visible faults   | per episode                                                          |
| never repaired   | per episode: visible faults still faulty at the last step            |
| wait             | steps from a visible fault to its repair (the repaired ones) [K]     |
| nearest          | distance from the faulty UAV to the nearest healthy one at the fault [F] |
| healthy          | healthy UAVs after each step, mean over episodes [T + 1]             |
"""

from __future__ import annotations

import torch


def fault_stats(pos: torch.Tensor, status: torch.Tensor) -> dict:
    """``pos`` float ``[E, T+1, N, 2]`` and ``status`` bool ``[E, T+1, N]`` (a trajectory's
    ``position`` and ``status``) -> the table above."""
    pos, dev = pos.float(), status.device
    episodes, steps, n = status.shape
    fault = status[:, :-1] & ~status[:, 1:]  # [E, T, N]: visible fault at step t+1
    # first healthy step at or after each step (steps if never), by a backward scan over time
    nxt = torch.full((episodes, steps, n), steps, device=dev)
    for t in range(steps - 1, -1, -1):
        later = nxt[:, t + 1] if t + 1 < steps else torch.full((episodes, n), steps, device=dev)
        nxt[:, t] = torch.where(status[:, t], t, later)
    after = torch.cat([nxt[:, 2:], torch.full((episodes, 1, n), steps, device=dev)], 1)  # t+2
    repaired = fault & (after < steps)
    wait = (after - torch.arange(1, steps, device=dev).view(1, -1, 1))[repaired].float()
    dist = (pos[:, 1:, :, None] - pos[:, 1:, None, :]).norm(dim=-1)  # [E, T, N, N]
    helper = status[:, 1:, None, :] & ~torch.eye(n, dtype=torch.bool, device=dev)
    nearest = torch.where(helper, dist, torch.inf).min(-1).values[fault]
    return {"visible faults": fault.sum().item() / episodes,
            "never repaired": (fault & ~repaired).sum().item() / episodes,
            "wait": wait, "nearest": nearest, "healthy": status.float().sum(-1).mean(0)}

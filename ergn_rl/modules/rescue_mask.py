"""Rescue-group attention mask (paper eq. 6-10, Figure 4).

For every faulty UAV ``f`` its *rescue group* is ``{f} | {j : adjacency[f, j]}``. Groups that share
a member (a UAV adjacent to two faulty UAVs, or a faulty UAV adjacent to another faulty one) merge,
transitively. Inside a (merged) group every pair is connected. The mask row of a UAV in a group is
its whole group; a UAV in no group keeps its adjacency row; the diagonal is always on.

Algorithm (vectorised over every leading batch dim and over the agents, no Python loop over either)
---------------------------------------------------------------------------------------------------
1. Membership ``G[f, j] = faulty[f] & (adjacency[f, j] | f == j)``; ``in_group[j] = G[:, j].any()``.
   Only the rows of faulty UAVs are kept: ``[*B, F, N]`` with ``F`` the largest number of faulty
   UAVs in any world of the batch (one host sync).
2. Connected components of the bipartite graph "group ``f`` -- member ``j``" by min-label
   propagation with pointer jumping: every UAV starts with its own index as label; one round takes,
   for every group, the minimum label of its members, gives every member the minimum over its
   groups, then jumps ``label = label[label]``. Labels only decrease and always name a UAV of the
   same component, so at the fixed point each component carries its smallest index. Rounds stop
   when no label changes (one host sync per round).
3. ``mask[i, k] = (in_group[i] & in_group[k] & label[i] == label[k])
   | (~in_group[i] & adjacency[i, k]) | i == k``.

Cost in N: building the mask (steps 1 and 3) is ``O(B N^2)`` elementwise bool work; each round of
step 2 is two masked minima over ``[*B, F, N]``, ``O(B F N)`` with ``F <= N`` faulty UAVs (no
``N^3`` matrix product anywhere). The number of rounds ``r`` is data dependent: a single checking
round when no groups merge (no round at all with no faulty UAV), otherwise it grows with the log
of the length of the longest chain of merging groups thanks to pointer jumping, bounded by ``N``.
Total ``O(B N^2 + r B F N)`` time, ``O(B N^2)`` memory.
"""

from __future__ import annotations

import torch
from tensordict import TensorDictBase
from tensordict.nn import TensorDictModuleBase
from tensordict.utils import NestedKey

__all__ = ["RescueMaskBuilder", "plain_mask", "rescue_mask"]

_MODES = ("rescue", "plain")


def _eye_like(adjacency: torch.Tensor) -> torch.Tensor:
    n = adjacency.shape[-1]
    return torch.eye(n, dtype=torch.bool, device=adjacency.device)


def _check(adjacency: torch.Tensor, status: torch.Tensor | None = None) -> None:
    if adjacency.dtype != torch.bool:
        raise TypeError(f"adjacency must be a bool tensor, got {adjacency.dtype}")
    if adjacency.ndim < 2 or adjacency.shape[-1] != adjacency.shape[-2]:
        raise ValueError(f"adjacency must have shape [*B, N, N], got {tuple(adjacency.shape)}")
    if status is not None:
        if status.dtype != torch.bool:
            raise TypeError(f"status must be a bool tensor, got {status.dtype}")
        if status.shape != adjacency.shape[:-1]:
            raise ValueError(
                f"status must have shape [*B, N] = {tuple(adjacency.shape[:-1])}, "
                f"got {tuple(status.shape)}"
            )


def plain_mask(adjacency: torch.Tensor) -> torch.Tensor:
    """DGN's mask: ``adjacency | eye`` (bool, ``[*B, N, N]``)."""
    _check(adjacency)
    return adjacency | _eye_like(adjacency)


def rescue_components(adjacency: torch.Tensor, status: torch.Tensor):
    """Rescue-group membership and component labels.

    Returns ``(in_group, label)``, both ``[*B, N]``: ``in_group[j]`` is True when UAV ``j`` belongs
    to at least one rescue group; ``label[j]`` (int64) is the smallest UAV index of ``j``'s merged
    group (``label[j] == j`` for a UAV in no group).
    """
    _check(adjacency, status)
    n = adjacency.shape[-1]
    device = adjacency.device
    faulty = ~status
    label = torch.arange(n, device=device).expand(status.shape)
    n_faulty = int(faulty.sum(-1).max()) if faulty.numel() else 0  # one host sync
    if n_faulty == 0:
        return torch.zeros_like(status), label
    # G[..., f, j]: UAV j is a member of faulty UAV f's group, kept for the faulty rows only:
    # sort faulty UAVs first, take F rows, blank the padding rows of healthy UAVs.
    order = torch.sort(status.to(torch.int8), dim=-1, stable=True).indices[..., :n_faulty]
    rows = torch.arange(order[..., 0].numel(), device=device).unsqueeze(-1)
    member = adjacency.reshape(-1, n, n)[rows, order.reshape(-1, n_faulty)]
    member = member.reshape(*order.shape, n)  # [*B, F, N]
    member = member.scatter(-1, order.unsqueeze(-1), True)  # f is in its own group
    member &= faulty.gather(-1, order).unsqueeze(-1)
    in_group = member.any(-2)
    # int32 halves the memory of the [*B, F, N] temporaries; the gather index needs int64.
    small = torch.int32 if n < 2**31 - 1 else torch.int64
    fill = torch.tensor(n, dtype=small, device=device)
    label_s = label.to(small)
    for _ in range(n + 1):
        # group f's label: min over its members j
        group_label = torch.where(member, label_s.unsqueeze(-2), fill).amin(-1)
        # member j's label: min over the groups f it belongs to
        new = torch.minimum(label_s, torch.where(member, group_label.unsqueeze(-1), fill).amin(-2))
        new = new.gather(-1, new.long())  # pointer jumping: label <- label[label]
        if torch.equal(new, label_s):
            break
        label_s = new
    return in_group, label_s.long()


def rescue_mask(adjacency: torch.Tensor, status: torch.Tensor) -> torch.Tensor:
    """The ERGN rescue-group mask (eq. 6-10, Figure 4).

    Args:
        adjacency: bool ``[*B, N, N]``, row ``i`` = the UAVs adjacent to ``i`` (self loops not
            needed).
            The group of a faulty UAV ``f`` is built from row ``f``.
        status: bool ``[*B, N]``, True = healthy, False = faulty.

    Returns:
        bool ``[*B, N, N]``: row ``i`` = the UAVs ``i`` attends to.

    Cost ``O(B N^2 + r B F N)`` time, ``O(B N^2)`` memory (``F`` faulty UAVs, ``r`` rounds: see
    the module docs).

    Examples:
        >>> import torch
        >>> adj = torch.zeros(6, 6, dtype=torch.bool)
        >>> for i, j in [(3, 1), (3, 5), (1, 0), (0, 2)]:
        ...     adj[i, j] = adj[j, i] = True
        >>> status = torch.ones(6, dtype=torch.bool)
        >>> status[3] = False  # agent 3 is faulty: group {1, 3, 5}
        >>> mask = rescue_mask(adj, status)
        >>> mask[1].nonzero().flatten().tolist()  # agent 1 drops neighbour 0, sees 3 and 5
        [1, 3, 5]
        >>> mask[0].nonzero().flatten().tolist()  # agent 0 is in no group: adjacency + self
        [0, 1, 2]
    """
    in_group, label = rescue_components(adjacency, status)
    # Labels of UAVs in no group are their own (unique) indices, so equal labels mean "same merged
    # group" for members and "itself" for the others: that term also gives the diagonal.
    label = label.to(torch.int32) if label.shape[-1] < 2**31 - 1 else label
    same = label.unsqueeze(-1) == label.unsqueeze(-2)
    return same | adjacency.masked_fill(in_group.unsqueeze(-1), False)


class RescueMaskBuilder(TensorDictModuleBase):
    """TensorDict module writing the attention mask of the ERGN (``mode="rescue"``) or of DGN
    (``mode="plain"``: ``adjacency | eye``).

    ================================  =========  ==============  ===============================
    key (default)                     dtype      shape           role
    ================================  =========  ==============  ===============================
    ``("agents", "adjacency")``       bool       ``[*B, N, N]``  in
    ``("agents", "status")``          bool       ``[*B, N]``     in (``mode="rescue"`` only)
    ``("agents", "mask")``            bool       ``[*B, N, N]``  out
    ================================  =========  ==============  ===============================

    Args:
        mode: ``"rescue"`` (eq. 6-10) or ``"plain"``.
        adjacency_key, status_key, out_key: where to read and write.

    Examples:
        >>> import torch
        >>> from tensordict import TensorDict
        >>> td = TensorDict({"agents": TensorDict({
        ...     "adjacency": torch.zeros(4, 3, 3, dtype=torch.bool),
        ...     "status": torch.ones(4, 3, dtype=torch.bool)}, batch_size=[4, 3])}, batch_size=[4])
        >>> RescueMaskBuilder()(td)["agents", "mask"].shape
        torch.Size([4, 3, 3])
    """

    def __init__(
        self,
        mode: str = "rescue",
        *,
        adjacency_key: NestedKey = ("agents", "adjacency"),
        status_key: NestedKey = ("agents", "status"),
        out_key: NestedKey = ("agents", "mask"),
    ):
        super().__init__()
        if mode not in _MODES:
            raise ValueError(f"mode must be one of {_MODES}, got {mode!r}")
        self.mode = mode
        self.in_keys = [adjacency_key, status_key] if mode == "rescue" else [adjacency_key]
        self.out_keys = [out_key]

    def forward(self, tensordict: TensorDictBase) -> TensorDictBase:
        adjacency = tensordict.get(self.in_keys[0])
        if self.mode == "rescue":
            mask = rescue_mask(adjacency, tensordict.get(self.in_keys[1]))
        else:
            mask = plain_mask(adjacency)
        tensordict.set(self.out_keys[0], mask)
        return tensordict

    def extra_repr(self) -> str:
        return f"mode={self.mode!r}, in_keys={self.in_keys}, out_keys={self.out_keys}"

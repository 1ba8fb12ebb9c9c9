"""Q-value head: MLP from agent features to one value per action."""

from __future__ import annotations

from collections.abc import Sequence

import torch
from tensordict.nn import TensorDictModule
from tensordict.utils import NestedKey
from torch import nn

__all__ = ["QHead", "QHeadNet"]


class QHeadNet(nn.Module):
    """Concatenate the inputs on the last dim, then ``Linear-ReLU`` per ``num_cells`` entry and a
    final ``Linear`` to ``num_actions``. With ``dueling=True`` the final layer writes a state
    value ``V`` and advantages ``A`` and returns ``V + A - mean(A)`` (Wang et al., 2016)."""

    def __init__(
        self,
        in_features: int,
        num_actions: int = 5,
        num_cells: Sequence[int] = (128,),
        device: torch.device | str | None = None,
        dueling: bool = False,
    ):
        super().__init__()
        self.dueling = dueling
        layers: list[nn.Module] = []
        width = in_features
        for cells in num_cells:
            layers += [nn.Linear(width, cells, device=device), nn.ReLU()]
            width = cells
        layers.append(nn.Linear(width, num_actions + int(dueling), device=device))
        self.mlp = nn.Sequential(*layers)

    def forward(self, *features: torch.Tensor) -> torch.Tensor:
        x = features[0] if len(features) == 1 else torch.cat(features, dim=-1)
        out = self.mlp(x)
        if not self.dueling:
            return out
        value, advantage = out[..., :1], out[..., 1:]
        return value + advantage - advantage.mean(-1, keepdim=True)


class QHead(TensorDictModule):
    """Per-agent action values, ready for TorchRL's ``QValueModule`` / ``QValueActor``.

    Keys (defaults):

    - in: ``in_keys`` (``[("agents", "embedding")]``), float ``[*B, N, F_k]`` each; several keys
      are concatenated on the last dim (skip links)
    - out: ``("agents", "action_value")``, float ``[*B, N, num_actions]``

    Args:
        in_features: total feature size, ``sum_k F_k``.
        num_actions: 5 in this scenario.
        num_cells: hidden widths of the MLP (``()`` gives a single linear layer).
        dueling: split the last layer into a state value and mean-free advantages.

    Examples:
        >>> import torch
        >>> from tensordict import TensorDict
        >>> head = QHead(256, in_keys=[("agents", "a"), ("agents", "b")])
        >>> td = TensorDict({"agents": TensorDict(
        ...     {"a": torch.randn(3, 128), "b": torch.randn(3, 128)}, batch_size=[3])})
        >>> head(td)["agents", "action_value"].shape
        torch.Size([3, 5])
    """

    def __init__(
        self,
        in_features: int,
        num_actions: int = 5,
        num_cells: Sequence[int] = (128,),
        *,
        in_keys: Sequence[NestedKey] = (("agents", "embedding"),),
        out_key: NestedKey = ("agents", "action_value"),
        device: torch.device | str | None = None,
        dueling: bool = False,
    ):
        net = QHeadNet(in_features, num_actions, tuple(num_cells), device=device, dueling=dueling)
        super().__init__(net, in_keys=list(in_keys), out_keys=[out_key])

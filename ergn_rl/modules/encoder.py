"""Per-agent observation encoder (paper eq. 5) and a per-agent MLP layer."""

from __future__ import annotations

import torch
from tensordict.nn import TensorDictModule
from tensordict.utils import NestedKey
from torch import nn

__all__ = ["AgentMLP", "Encoder"]


def _linear_relu(in_features: int, out_features: int, device) -> nn.Sequential:
    return nn.Sequential(nn.Linear(in_features, out_features, device=device), nn.ReLU())


class Encoder(TensorDictModule):
    """``h_i = ReLU(W x_i)`` (eq. 5), shared by every UAV.

    ===============================  ======  ====================  ====
    key (default)                    dtype   shape                 role
    ===============================  ======  ====================  ====
    ``("agents", "observation")``    float   ``[*B, N, obs_dim]``  in
    ``("agents", "embedding")``      float   ``[*B, N, hidden]``   out
    ===============================  ======  ====================  ====

    Examples:
        >>> import torch
        >>> from tensordict import TensorDict
        >>> enc = Encoder(32, 128)
        >>> td = TensorDict({"agents": TensorDict(
        ...     {"observation": torch.randn(2, 10, 32)}, batch_size=[2, 10])}, batch_size=[2])
        >>> enc(td)["agents", "embedding"].shape
        torch.Size([2, 10, 128])
    """

    def __init__(
        self,
        obs_dim: int,
        hidden: int = 128,
        *,
        in_key: NestedKey = ("agents", "observation"),
        out_key: NestedKey = ("agents", "embedding"),
        device: torch.device | str | None = None,
    ):
        net = _linear_relu(obs_dim, hidden, device)
        super().__init__(net, in_keys=[in_key], out_keys=[out_key])


class AgentMLP(TensorDictModule):
    """``h_i = ReLU(W h_i)``: one per-agent dense layer, no communication.

    The ``dqn`` variant uses it where the other variants have a graph-attention layer, so every
    variant has the same depth. Reads ``in_key`` ``[*B, N, in_features]``, writes ``out_key``
    ``[*B, N, out_features]`` (defaults: read and overwrite ``("agents", "embedding")``).
    """

    def __init__(
        self,
        in_features: int,
        out_features: int = 128,
        *,
        in_key: NestedKey = ("agents", "embedding"),
        out_key: NestedKey | None = None,
        device: torch.device | str | None = None,
    ):
        super().__init__(
            _linear_relu(in_features, out_features, device),
            in_keys=[in_key],
            out_keys=[in_key if out_key is None else out_key],
        )

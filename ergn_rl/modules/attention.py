"""Masked graph attention (paper eq. 11-14)."""

from __future__ import annotations

import math

import torch
import torch.nn.functional as F
from tensordict.nn import TensorDictModule
from tensordict.utils import NestedKey
from torch import nn

__all__ = ["GraphAttention", "GraphAttentionNet"]


class GraphAttentionNet(nn.Module):
    """Plain-tensor masked multi-head attention over the agents.

    ``q, k, v = W^q h, W^k h, W^v h`` (eq. 11); ``alpha = q k^T / sqrt(d)`` (eq. 12) with every
    entry outside ``mask | eye`` set to ``-inf`` before the softmax, so non-neighbours get exactly
    zero weight and no row is empty (eq. 12-13); ``b_i = sum_j alpha_ij v_j`` (eq. 13), heads
    concatenated; ``h_i = ReLU(W b_i)`` (eq. 14).

    Args:
        in_features: size of the input embedding.
        out_features: size of the output embedding (128 in the paper).
        heads: number of attention heads (1 in the paper). ``head_dim`` defaults to
            ``out_features // heads``.
        head_dim: per-head query/key/value size.
        device: parameter device.

    The forward uses ``torch.nn.functional.scaled_dot_product_attention`` with the boolean mask
    (a fused kernel, about 2x faster than the explicit masked softmax at N = 1000 on CPU);
    :meth:`attention_weights` computes the same weights explicitly.

    Shapes: ``h`` ``[*B, N, in_features]``, ``mask`` bool ``[*B, N, N]``
    -> ``[*B, N, out_features]``.
    Cost ``O(B N^2 heads head_dim)`` time and ``O(B heads N^2)`` memory.
    """

    def __init__(
        self,
        in_features: int,
        out_features: int = 128,
        heads: int = 1,
        head_dim: int | None = None,
        device: torch.device | str | None = None,
    ):
        super().__init__()
        if heads < 1:
            raise ValueError(f"heads must be >= 1, got {heads}")
        if head_dim is None:
            if out_features % heads:
                raise ValueError(
                    f"heads ({heads}) must divide out_features ({out_features}) "
                    "when head_dim is not given"
                )
            head_dim = out_features // heads
        self.heads = heads
        self.head_dim = head_dim
        inner = heads * head_dim
        self.query = nn.Linear(in_features, inner, device=device)
        self.key = nn.Linear(in_features, inner, device=device)
        self.value = nn.Linear(in_features, inner, device=device)
        self.out = nn.Linear(inner, out_features, device=device)

    def attention_weights(self, h: torch.Tensor, mask: torch.Tensor) -> torch.Tensor:
        """Softmax weights ``[*B, heads, N, N]`` (exactly 0 outside ``mask | eye``)."""
        return self._weights(self._split(self.query(h)), self._split(self.key(h)), mask)

    def _split(self, x: torch.Tensor) -> torch.Tensor:
        # [*B, N, heads * d] -> [*B, heads, N, d]
        return x.unflatten(-1, (self.heads, self.head_dim)).transpose(-3, -2)

    def _weights(self, q: torch.Tensor, k: torch.Tensor, mask: torch.Tensor) -> torch.Tensor:
        n = mask.shape[-1]
        allowed = mask | torch.eye(n, dtype=torch.bool, device=mask.device)
        scores = torch.matmul(q, k.transpose(-1, -2)) / math.sqrt(self.head_dim)
        scores = scores.masked_fill(~allowed.unsqueeze(-3), float("-inf"))
        return torch.softmax(scores, dim=-1)

    def forward(self, h: torch.Tensor, mask: torch.Tensor) -> torch.Tensor:
        if mask.dtype != torch.bool:
            raise TypeError(f"mask must be bool, got {mask.dtype}")
        q, k, v = (self._split(f(h)) for f in (self.query, self.key, self.value))
        n = mask.shape[-1]
        allowed = mask | torch.eye(n, dtype=torch.bool, device=mask.device)
        # fused kernel, same maths as ``self._weights`` (bool mask: -inf outside, exact zeros)
        b = F.scaled_dot_product_attention(q, k, v, attn_mask=allowed.unsqueeze(-3))
        b = b.transpose(-3, -2).flatten(-2)  # [*B, N, heads * d]
        return torch.relu(self.out(b))


class GraphAttention(TensorDictModule):
    """TensorDict wrapper of :class:`GraphAttentionNet` (eq. 11-14).

    ===============================  ======  =======================  ====
    key (default)                    dtype   shape                    role
    ===============================  ======  =======================  ====
    ``("agents", "embedding")``      float   ``[*B, N, in_features]``  in
    ``("agents", "mask")``           bool    ``[*B, N, N]``           in
    ``("agents", "embedding")``      float   ``[*B, N, out_features]`` out
    ===============================  ======  =======================  ====

    Stack several (``gat_layers``) by chaining them in a ``TensorDictSequential``; the output key
    defaults to the input key, so a stack overwrites the embedding layer by layer.

    Examples:
        >>> import torch
        >>> from tensordict import TensorDict
        >>> gat = GraphAttention(16, 16, heads=2)
        >>> td = TensorDict({"agents": TensorDict({
        ...     "embedding": torch.randn(5, 4, 16),
        ...     "mask": torch.ones(5, 4, 4, dtype=torch.bool)}, batch_size=[5, 4])}, batch_size=[5])
        >>> gat(td)["agents", "embedding"].shape
        torch.Size([5, 4, 16])
    """

    def __init__(
        self,
        in_features: int,
        out_features: int = 128,
        heads: int = 1,
        head_dim: int | None = None,
        *,
        in_key: NestedKey = ("agents", "embedding"),
        mask_key: NestedKey = ("agents", "mask"),
        out_key: NestedKey | None = None,
        device: torch.device | str | None = None,
    ):
        net = GraphAttentionNet(in_features, out_features, heads, head_dim, device=device)
        super().__init__(
            net, in_keys=[in_key, mask_key], out_keys=[in_key if out_key is None else out_key]
        )

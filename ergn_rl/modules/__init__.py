"""Reusable TensorDict modules of the ERGN chain (paper section 2.3).

- :class:`Encoder` (eq. 5): ``("agents", "observation")`` -> ``("agents", "embedding")``
- :class:`RescueMaskBuilder` (eq. 6-10): ``("agents", "adjacency")``, ``("agents", "status")``
  -> ``("agents", "mask")``; plain functions :func:`rescue_mask`, :func:`plain_mask`
- :class:`GraphAttention` (eq. 11-14): ``("agents", "embedding")``, ``("agents", "mask")``
  -> ``("agents", "embedding")``
- :class:`AgentLSTM` (eq. 15-19): features, ``("agents", "recurrent_state_h"/"_c")``,
  ``"is_init"`` -> ``("agents", "memory")``, ``("next", "agents", "recurrent_state_h"/"_c")``
- :class:`QHead`: features -> ``("agents", "action_value")``
- :class:`AgentMLP`: a per-agent dense layer (the ``dqn`` variant's stand-in for attention)

Every key is a constructor argument; see ``docs/modules.md``.
"""

from ergn_rl.modules.attention import GraphAttention, GraphAttentionNet
from ergn_rl.modules.encoder import AgentMLP, Encoder
from ergn_rl.modules.q_head import QHead, QHeadNet
from ergn_rl.modules.recurrent import AgentLSTM
from ergn_rl.modules.rescue_mask import (
    RescueMaskBuilder,
    plain_mask,
    rescue_components,
    rescue_mask,
)

__all__ = [
    "AgentLSTM",
    "AgentMLP",
    "Encoder",
    "GraphAttention",
    "GraphAttentionNet",
    "QHead",
    "QHeadNet",
    "RescueMaskBuilder",
    "plain_mask",
    "rescue_components",
    "rescue_mask",
]

"""Policies: the four learned variants (``dqn``, ``dgn``, ``ergn``, ``ergn_lstm``)."""

from ergn_rl.policies.factory import (
    DQN_LOSS_KEYS,
    NUM_ACTIONS,
    VARIANTS,
    make_qvalue_actor,
    make_value_network,
    value_net_primers,
)

__all__ = [
    "DQN_LOSS_KEYS",
    "NUM_ACTIONS",
    "VARIANTS",
    "make_qvalue_actor",
    "make_value_network",
    "value_net_primers",
]

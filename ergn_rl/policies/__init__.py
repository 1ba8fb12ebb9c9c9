"""Policies: the four learned variants (``dqn``, ``dgn``, ``ergn``, ``ergn_lstm``) and the
scripted baselines (``random``, ``frontier``)."""

from ergn_rl.policies.factory import (
    DQN_LOSS_KEYS,
    NUM_ACTIONS,
    VARIANTS,
    make_qvalue_actor,
    make_value_network,
    value_net_primers,
)
from ergn_rl.policies.scripted import FrontierExplorer, RandomPolicy, make_scripted_policy

__all__ = [
    "DQN_LOSS_KEYS",
    "NUM_ACTIONS",
    "VARIANTS",
    "FrontierExplorer",
    "RandomPolicy",
    "make_qvalue_actor",
    "make_scripted_policy",
    "make_value_network",
    "value_net_primers",
]

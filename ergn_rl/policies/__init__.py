"""Policies: the four learned variants (``dqn``, ``dgn``, ``ergn``, ``ergn_lstm``; also the
bodies of the other training algorithms, ``algo.body``), the scripted baselines (``random``, the
decentralised ``local_frontier``, the centralised ``frontier``), and checkpoints (save, load,
upgrade) with the one policy loader.

This package imports neither ``ergn_rl.training`` nor ``ergn_rl.evaluation``.
"""

from ergn_rl.policies.checkpoint import (
    CheckpointError,
    load_checkpoint,
    save_checkpoint,
    upgrade,
)
from ergn_rl.policies.factory import (
    BODIES,
    DQN_LOSS_KEYS,
    LOGITS,
    NUM_ACTIONS,
    VARIANTS,
    make_qvalue_actor,
    make_value_network,
    value_net_primers,
)
from ergn_rl.policies.grid import GUIDE_MASK
from ergn_rl.policies.loader import (
    load_policy,
    make_greedy_actor,
    make_value_net_from_cfg,
    policy_from_checkpoint,
)
from ergn_rl.policies.noise import ActionNoise, noise_seed, with_action_noise
from ergn_rl.policies.scripted import (
    SCRIPTED,
    FrontierExplorer,
    LocalFrontierExplorer,
    RandomPolicy,
    ReferenceFrontierExplorer,
    make_scripted_policy,
)

__all__ = [
    "ActionNoise",
    "BODIES",
    "CheckpointError",
    "DQN_LOSS_KEYS",
    "LOGITS",
    "NUM_ACTIONS",
    "VARIANTS",
    "FrontierExplorer",
    "GUIDE_MASK",
    "LocalFrontierExplorer",
    "RandomPolicy",
    "ReferenceFrontierExplorer",
    "SCRIPTED",
    "load_checkpoint",
    "load_policy",
    "make_greedy_actor",
    "make_qvalue_actor",
    "make_scripted_policy",
    "make_value_net_from_cfg",
    "make_value_network",
    "noise_seed",
    "policy_from_checkpoint",
    "save_checkpoint",
    "upgrade",
    "value_net_primers",
    "with_action_noise",
]

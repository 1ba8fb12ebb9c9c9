"""The one loader that evaluation, selection, diagnostics, export and users share.

    >>> from ergn_rl import load_policy
    >>> policy, env = load_policy("docs/results/runs/p7_ergn_lstm_default_s4/policy.pt",
    ...                           batch_size=[8], seed=0, uavs=20)
    >>> env.rollout(200, policy)["next", "coverage"].shape
    torch.Size([8, 200, 1])
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from pathlib import Path

import torch
from omegaconf import DictConfig

from ergn_rl.envs import UAVExplorationEnv, make_env, observation_dim, scenario_fields
from ergn_rl.policies.checkpoint import config_of, load_checkpoint
from ergn_rl.policies.factory import make_qvalue_actor, make_value_network, value_net_primers

#: the ``algo`` fields that shape the network: a resumed run must keep them
MODEL_FIELDS = ("name", "hidden", "gat_layers", "heads", "q_hidden", "lstm_hidden",
                "lstm_layers", "lstm_position", "lstm_cell", "dueling")


def make_value_net_from_cfg(algo: DictConfig | Mapping, obs_dim: int,
                            device=None) -> torch.nn.Module:
    """:func:`~ergn_rl.policies.make_value_network` from an ``algo`` config node."""
    return make_value_network(
        algo["name"], obs_dim, hidden=algo["hidden"], gat_layers=algo["gat_layers"],
        heads=algo["heads"], q_hidden=tuple(algo["q_hidden"]), lstm_hidden=algo["lstm_hidden"],
        lstm_layers=algo["lstm_layers"], lstm_position=algo["lstm_position"],
        lstm_cell=algo["lstm_cell"], dueling=bool(algo["dueling"]), device=device)


def check_observation_fits(trained: dict, scenario: dict) -> int:
    """The observation size of ``scenario``; a ``ValueError`` naming the fields when it differs
    from the one the network was trained on (``trained``: its scenario fields)."""
    obs_dim, trained_dim = observation_dim(**scenario), observation_dim(**trained)
    if obs_dim != trained_dim:
        raise ValueError(
            f"invalid config: env.size={scenario.get('size')} gives obs_dim {obs_dim}, but the "
            f"checkpoint was trained with obs_dim {trained_dim} (size {trained.get('size')}, "
            f"position_bits {trained.get('position_bits')}): the binary position code has "
            "env.position_bits bits per coordinate (null: ceil(log2 size)), so only maps whose "
            "coordinates fit the trained code, with the same observation switches, can reuse "
            "it; train with env.position_bits=6 to run one policy on maps up to 64 x 64")
    return obs_dim


def policy_from_checkpoint(ckpt: dict, scenario: dict, device="cpu") -> tuple:
    """``(greedy QValueActor in eval mode, primers)`` from a loaded checkpoint, for the
    scenario fields it will run on."""
    trained = config_of(ckpt)
    obs_dim = check_observation_fits(scenario_fields(trained.env), scenario)
    value_net = make_value_net_from_cfg(trained.algo, obs_dim, device)
    value_net.load_state_dict(ckpt["value_net"])
    n_agents = int(scenario.get("uavs", trained.env.uavs))
    spec = UAVExplorationEnv(**scenario, batch_size=[1]).full_action_spec_unbatched.to(device)
    policy = make_qvalue_actor(value_net, spec)
    return policy.eval(), tuple(value_net_primers(value_net, n_agents))


def load_policy(path: str | Path, batch_size: Sequence[int] | int = (1,), seed: int | None = 0,
                device: str | torch.device = "cpu", **env_overrides) -> tuple:
    """``(policy, env)``: a checkpoint's greedy policy and an environment to run it in.

    Args:
        path: a checkpoint ``.pt`` (full or slim) or a run directory (its ``last.pt``).
        batch_size: worlds stepped at once, e.g. ``[100]``.
        seed: the environment's seed.
        device: where the network and the worlds live.
        **env_overrides: scenario fields replacing the checkpoint's, e.g. ``uavs=20``.

    The environment is the checkpoint's scenario with the overrides, plus ``InitTracker``,
    ``RewardSum`` and the LSTM primers the policy needs, so ``env.rollout(200, policy)`` runs.
    Raises :class:`~ergn_rl.policies.checkpoint.CheckpointError` for a missing or broken file
    and ``ValueError`` naming the field for an override the network cannot run with.
    """
    ckpt = load_checkpoint(path, map_location=device)
    scenario = {**scenario_fields(config_of(ckpt).env), **env_overrides}
    policy, primers = policy_from_checkpoint(ckpt, scenario, device)
    batch = batch_size if isinstance(batch_size, int) else int(torch.Size(batch_size).numel())
    return policy, make_env(scenario, batch, device, seed, primers)

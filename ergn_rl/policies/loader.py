"""The one loader that evaluation, selection, diagnostics, export and users share.

    >>> from ergn_rl import load_policy
    >>> policy, env = load_policy("docs/results/runs/p7_ergn_lstm_default_s4/policy.pt",
    ...                           batch_size=[8], seed=0, uavs=20)
    >>> env.rollout(200, policy)["next", "coverage"].shape
    torch.Size([8, 200, 1])
"""

from __future__ import annotations

import inspect
from collections.abc import Mapping, Sequence
from pathlib import Path

import torch
from omegaconf import DictConfig

from ergn_rl.envs import UAVExplorationEnv, make_env, observation_dim, scenario_fields
from ergn_rl.envs import validate_config as validate_scenario
from ergn_rl.envs.config import BUCKETS_DIRECTION, BUCKETS_NEAR_FAR, position_bits
from ergn_rl.envs.keys import ACTION_VALUE
from ergn_rl.policies.checkpoint import config_of, load_checkpoint
from ergn_rl.policies.factory import (
    LOGITS,
    POLICY_GRADIENT,
    body_variant,
    make_qvalue_actor,
    make_value_network,
    policy_label,
    value_net_primers,
)

#: the ``algo`` fields that shape the network: a resumed run must keep them
MODEL_FIELDS = ("name", "body", "hidden", "gat_layers", "heads", "q_hidden", "skip",
                "lstm_hidden", "lstm_layers", "lstm_position", "lstm_cell", "dueling")


def output_key(algo: DictConfig | Mapping) -> tuple[str, str]:
    """Where the policy network writes its 5 outputs: Q-values, or a PPO actor's logits."""
    return LOGITS if algo["name"] in POLICY_GRADIENT else ACTION_VALUE


def make_value_net_from_cfg(algo: DictConfig | Mapping, obs_dim: int,
                            device=None) -> torch.nn.Module:
    """:func:`~ergn_rl.policies.make_value_network` from an ``algo`` config node: a variant's
    Q network, the per-UAV Q network of ``qmix`` / ``vdn`` or the actor of ``mappo`` / ``ippo``
    (its body is ``algo.body``); ``.variant`` is the run's label (``mappo_ergn``)."""
    net = make_value_network(
        body_variant(algo), obs_dim, hidden=algo["hidden"], gat_layers=algo["gat_layers"],
        heads=algo["heads"], q_hidden=tuple(algo["q_hidden"]), lstm_hidden=algo["lstm_hidden"],
        lstm_layers=algo["lstm_layers"], lstm_position=algo["lstm_position"],
        lstm_cell=algo["lstm_cell"], skip=bool(algo.get("skip", True)),
        dueling=bool(algo["dueling"]), out_key=output_key(algo), device=device)
    net.variant = policy_label(algo)
    return net


def make_greedy_actor(net: torch.nn.Module, algo: DictConfig | Mapping, action_spec):
    """The greedy policy over a :func:`make_value_net_from_cfg` network: TorchRL's
    ``QValueActor``, the argmax of the Q-values or of the actor's logits (a categorical
    policy's mode, as ``ProbabilisticActor`` in deterministic mode picks it)."""
    return make_qvalue_actor(net, action_spec, action_value_key=output_key(algo))


#: the observation switches besides the position code: what the network reads of each
SWITCHES = {
    "view_radius": lambda r: f"a {2 * int(r) + 1} x {2 * int(r) + 1} explored patch",
    "beacon_radius": lambda r: "the 6 beacon inputs" if r > 0 else "no beacons",
    "unexplored_beacon_radius": lambda r: ("the 3 unexplored-beacon inputs" if r > 0
                                           else "no unexplored beacon"),
    "frontier_sensors": lambda on: "the 4 frontier sensors" if on else "no frontier sensors",
    "near_offsets": lambda on: (f"{BUCKETS_NEAR_FAR if on else BUCKETS_DIRECTION} neighbour "
                                "buckets per status"),
}
_DEFAULTS = {k: p.default for k, p in inspect.signature(observation_dim).parameters.items()}


def _text(value) -> str:
    if value is None:
        return "null"
    return str(value).lower() if isinstance(value, bool) else str(value)


def _whole(value):
    """``2.0`` as ``2`` (as the scenario's validation accepts it); anything else unchanged."""
    return int(value) if isinstance(value, float) and value.is_integer() else value


def _bits(fields: dict) -> int:
    """The width of a scenario's binary position code."""
    pb = fields.get("position_bits", _DEFAULTS["position_bits"])
    return position_bits(fields.get("size", _DEFAULTS["size"])) if pb is None else pb


def _position_mismatch(trained: dict, scenario: dict) -> str | None:
    """Why ``scenario``'s position code is not the trained one (None: it is, or a field is of
    the wrong type, which validation reports)."""
    size, pb = (_whole(scenario.get(k, _DEFAULTS[k])) for k in ("size", "position_bits"))
    if not (type(size) is int and size >= 1 and (pb is None or type(pb) is int)):
        return None
    t, need, was = _bits(trained), position_bits(size), trained.get("position_bits")
    bits = need if pb is None else pb
    if bits == t and need <= bits:
        return None
    if need <= t and pb != was:  # this command changed the code's width
        return (f"env.position_bits={_text(pb)} does not fit the checkpoint, trained with "
                f"{t}-bit position codes (env.position_bits={_text(was)}); allowed: {t}")
    sizes = (f"an integer <= {2 ** t}" if pb == t else
             f"an integer in [{2 ** (t - 1) + 1 if t > 1 else 1}, {2 ** t}], or up to "
             f"{2 ** t} with env.position_bits={t}")
    hint = (f" (a policy trained with env.position_bits={need} runs on maps up to "
            f"{2 ** need} x {2 ** need})" if need > t else "")
    return (f"env.size={size} gives {need}-bit position codes (env.position_bits="
            f"{_text(pb)}), but the checkpoint was trained with {t}-bit ones; allowed: "
            f"{sizes}{hint}")


def _switch_mismatch(trained: dict, scenario: dict) -> str | None:
    """The first observation switch whose inputs differ from the trained ones (None: none)."""
    for name, reads in SWITCHES.items():
        was, now = (d.get(name, _DEFAULTS[name]) for d in (trained, scenario))
        if reads(was) != reads(now):
            allowed = "an integer >= 1" if name.endswith("beacon_radius") and was > 0 else (
                _text(was))
            return (f"env.{name}={_text(now)} does not fit the checkpoint, trained with "
                    f"env.{name}={_text(was)} (its network reads {reads(was)}, this scenario "
                    f"gives {reads(now)}); allowed: {allowed}")
    return None


def check_observation_fits(trained: dict, scenario: dict) -> int:
    """The observation size of ``scenario``; a ``ValueError`` naming the field when the
    scenario is invalid or its observation is not the one the network was trained on
    (``trained``: its scenario fields): the position code (``env.position_bits``, or
    ``env.size`` when the code no longer fits) or a switch (:data:`SWITCHES`). ``env.uavs``
    is free: every variant shares its weights across the UAVs."""
    problem = _position_mismatch(trained, scenario)
    if problem is None:
        try:
            validate_scenario(**scenario)
        except (TypeError, ValueError) as err:
            problem = f"env.{err}"
    problem = problem or _switch_mismatch(trained, scenario)
    if problem:
        raise ValueError(f"invalid config: {problem}")
    return observation_dim(**scenario)


def policy_from_checkpoint(ckpt: dict, scenario: dict, device="cpu") -> tuple:
    """``(greedy QValueActor in eval mode, primers)`` from a loaded checkpoint (any training
    algorithm: its ``value_net`` is the policy's network), for the scenario it will run on."""
    trained = config_of(ckpt)
    obs_dim = check_observation_fits(scenario_fields(trained.env), scenario)
    value_net = make_value_net_from_cfg(trained.algo, obs_dim, device)
    value_net.load_state_dict(ckpt["value_net"])
    n_agents = int(scenario.get("uavs", trained.env.uavs))
    spec = UAVExplorationEnv(**scenario, batch_size=[1]).full_action_spec_unbatched.to(device)
    policy = make_greedy_actor(value_net, trained.algo, spec)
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

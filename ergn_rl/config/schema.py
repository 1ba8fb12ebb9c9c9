"""Every config field's type and allowed range, in one table, checked before any work starts.

``FIELDS`` maps a dotted field name to a :class:`Field` (a predicate plus the text of what is
allowed). :func:`validate_config` walks it, then runs the few checks that relate two fields
(``CROSS_CHECKS``), and raises :class:`ConfigError` naming the first bad field::

    invalid config: td.gamma=1.5; allowed: a number in [0, 1]

The scenario fields (``env.*`` but ``batch``) belong to the environment, which validates them
itself (:func:`ergn_rl.envs.validate_config`): they are checked here by calling it, so their
rules stay in one place too. ``algo.*`` of a scripted baseline has only ``name``; the fields
of one training algorithm (``algo.body``, ``algo.ppo.*`` ...) are in :data:`ALGO_FIELDS`.
"""

from __future__ import annotations

import importlib.util
from collections.abc import Callable
from dataclasses import dataclass

import torch
from omegaconf import DictConfig, OmegaConf

from ergn_rl.envs import validate_config as validate_scenario
from ergn_rl.envs.factory import scenario_fields
from ergn_rl.policies.factory import (
    BODIES,
    LSTM_CELLS,
    LSTM_POSITIONS,
    POLICY_GRADIENT,
    VALUE_DECOMPOSITION,
    VARIANTS,
)
from ergn_rl.policies.scripted import SCRIPTED


class ConfigError(ValueError):
    """A user error in the config: the message names the field and the allowed values."""


@dataclass(frozen=True)
class Field:
    ok: Callable[[object], bool]
    allowed: str


def _int(x) -> bool:
    return isinstance(x, int) and not isinstance(x, bool)


def _num(x) -> bool:
    return isinstance(x, (int, float)) and not isinstance(x, bool)


def int_at_least(low: int) -> Field:
    return Field(lambda x: _int(x) and x >= low, f"an integer >= {low}")


def number_in(low: float, high: float, low_open: bool = False) -> Field:
    bracket = "(" if low_open else "["
    return Field(lambda x: _num(x) and (x > low if low_open else x >= low) and x <= high,
                 f"a number in {bracket}{low:g}, {high:g}]")


def positive(nullable: bool = False) -> Field:
    return Field(lambda x: (nullable and x is None) or (_num(x) and x > 0),
                 "a number > 0" + (" or null" if nullable else ""))


def non_negative() -> Field:
    return Field(lambda x: _num(x) and x >= 0, "a number >= 0")


def one_of(*options) -> Field:
    """Exactly one of ``options``; a bool matches only a bool (``1`` is not ``true``)."""
    def ok(x) -> bool:
        return any(x == o and isinstance(x, bool) == isinstance(o, bool) for o in options)

    return Field(ok, " | ".join(str(o).lower() if isinstance(o, bool) else str(o)
                                for o in options))


BOOL = one_of(True, False)
LEARNED, BASELINES = VARIANTS + VALUE_DECOMPOSITION + POLICY_GRADIENT, tuple(SCRIPTED)
RECIPE_FIELD = Field(lambda x: isinstance(x, str) and x.isidentifier(), "a recipe name")

#: the training config's fields (``algo.*`` of the learned variants included)
FIELDS: dict[str, Field] = {
    "seed": int_at_least(0),
    "device": Field(lambda x: isinstance(x, str) and (x in ("cpu", "auto") or x == "cuda"
                                                      or (x.startswith("cuda:")
                                                          and x[5:].isdigit())),
                    "cpu | cuda | cuda:K | auto"),
    "resume": Field(lambda x: x is None or isinstance(x, str), "a checkpoint path or null"),
    "overwrite": BOOL,
    "threads": int_at_least(0),
    "recipe_name": RECIPE_FIELD,
    "algo.name": one_of(*LEARNED, *BASELINES),
    "algo.scripted": BOOL,
    "algo.hidden": int_at_least(1),
    "algo.gat_layers": int_at_least(1),
    "algo.heads": int_at_least(1),
    "algo.q_hidden": Field(lambda x: isinstance(x, (list, tuple)) and all(
        _int(h) and h >= 1 for h in x), "a list of integers >= 1"),
    "algo.dueling": BOOL,
    "algo.lstm_hidden": int_at_least(1),
    "algo.lstm_layers": int_at_least(1),
    "algo.lstm_position": one_of(*LSTM_POSITIONS),
    "algo.lstm_cell": one_of(*LSTM_CELLS),
    "env.batch": int_at_least(1),
    "loop.total_frames": int_at_least(1),
    "loop.frames_per_batch": int_at_least(1),
    "loop.init_random_frames": int_at_least(0),
    "loop.updates_per_batch": int_at_least(1),
    "loop.checkpoint_every": int_at_least(0),
    "loop.exact_resume": BOOL,
    "loop.log_every": int_at_least(1),
    "loop.progress": one_of("auto", "bar", "lines", "off"),
    "optim.lr": positive(),
    "optim.max_grad_norm": positive(nullable=True),
    "speed.fused_adam": BOOL,
    "speed.fast_kernels": BOOL,
    "speed.autocast": Field(lambda x: x in (None, "bf16"), "null | bf16"),
    "replay.buffer_size": int_at_least(1),
    "replay.buffer_gb": positive(nullable=True),
    "replay.storage": one_of("tensor", "memmap"),
    "replay.sampler": one_of("uniform", "prioritized"),
    "replay.batch_size": int_at_least(1),
    "replay.seq_len": int_at_least(1),
    "replay.burn_in": int_at_least(0),
    "explore.eps_init": number_in(0, 1),
    "explore.eps_end": number_in(0, 1),
    "explore.eps_frames": int_at_least(0),
    "explore.guide": one_of("random", "frontier"),
    "explore.guide_uniform": number_in(0, 1),
    "td.gamma": number_in(0, 1),
    "td.n_step": int_at_least(1),
    "td.double_dqn": BOOL,
    "td.loss": one_of("l2", "smooth_l1", "l1"),
    "td.target_update": one_of("soft", "hard"),
    "td.tau": number_in(0, 1, low_open=True),
    "td.hard_update_interval": int_at_least(1),
    "td.margin_coef": non_negative(),
    "td.margin": non_negative(),
    "reward.scale": positive(),
    "reward.team": number_in(0, 1),
    "reward.rescuer_bonus": non_negative(),
    "reward.stranded_bonus": non_negative(),
    "collector.kind": one_of("sync", "multi_sync", "ray"),
    "collector.workers": int_at_least(1),
    "collector.address": Field(lambda x: x is None or isinstance(x, str),
                               "null (a local loopback instance) | auto | host:port"),
    "logger.backend": one_of("csv", "wandb", "tensorboard", "none"),
    "logger.project": Field(lambda x: isinstance(x, str), "a name"),
    "logger.mode": one_of("offline", "online", "disabled"),
    "eval.episodes": int_at_least(0),
    "eval.seed": Field(lambda x: x is None or (_int(x) and x >= 0),
                       "an integer >= 0, or null (seed + 10000)"),
}

_BODY = {"algo.body": one_of(*BODIES), "algo.skip": BOOL}
_PPO = {
    "algo.ppo.gamma": number_in(0, 1),
    "algo.ppo.lmbda": number_in(0, 1),
    "algo.ppo.clip_epsilon": number_in(0, 1, low_open=True),
    "algo.ppo.entropy_coef": non_negative(),
    "algo.ppo.critic_coef": non_negative(),
    "algo.ppo.clip_value": positive(nullable=True),
    "algo.ppo.loss_critic": one_of("l2", "smooth_l1", "l1"),
    "algo.ppo.value_norm": one_of("popart", "none"),
    "algo.ppo.epochs": int_at_least(1),
    "algo.ppo.minibatches": int_at_least(1),
    "algo.ppo.lr": positive(),
    "algo.ppo.adam_eps": positive(),
    "algo.ppo.max_grad_norm": positive(nullable=True),
    "algo.ppo.critic_hidden": int_at_least(1),
    "algo.ppo.critic_depth": int_at_least(1),
}
#: the fields only some training algorithms have (required for them, checked when present)
ALGO_FIELDS: dict[str, dict[str, Field]] = {
    "qmix": {**_BODY, "algo.mixing_embed_dim": int_at_least(1)},
    "vdn": _BODY,
    "mappo": {**_BODY, **_PPO},
    "ippo": {**_BODY, **_PPO},
}

#: the search config's own fields (``python -m ergn_rl.search``; ``conf/search.yaml``)
SEARCH_FIELDS: dict[str, Field] = {
    "space": Field(lambda x: isinstance(x, str) and x.isidentifier(), "a search space name"),
    "params": Field(lambda x: isinstance(x, dict), "field: distribution entries"),
    "fixed": Field(lambda x: isinstance(x, list) and all(isinstance(o, str) for o in x),
                   "a list of train overrides"),
    "n_trials": int_at_least(1),
    "jobs": int_at_least(1),
    "threads": int_at_least(1),
    "sampler_seed": int_at_least(0),
    "seed_offset": int_at_least(0),
    "val_episodes": int_at_least(1),
    "val_seed": int_at_least(0),
    "keep_replay": BOOL,
    "report_only": BOOL,
    "keep_copy": Field(lambda x: x is None or (isinstance(x, str) and x.endswith(".db")),
                       "a path ending in .db or null"),
}

#: the evaluation config's own fields (``env.*`` and ``algo.name`` as above)
EVAL_FIELDS: dict[str, Field] = {
    "checkpoint": Field(lambda x: x is None or isinstance(x, str), "a .pt file, a run dir or null"),
    "episodes": int_at_least(1),
    "seed": int_at_least(0),
    "device": FIELDS["device"],
    "gif": BOOL,
    "gif_every": int_at_least(1),
    "label": Field(lambda x: x is None or isinstance(x, str), "a name or null"),
    "out_dir": Field(lambda x: x is None or isinstance(x, str), "a directory or null"),
    "act_epsilon": number_in(0.0, 1.0),  # each UAV's own random action (policies/noise.py)
}


def check(cond: bool, field: str, value, allowed: str) -> None:
    """Raise :class:`ConfigError` ``invalid config: FIELD=VALUE; allowed: ALLOWED``."""
    if not cond:
        raise ConfigError(f"invalid config: {field}={value!r}; allowed: {allowed}")


def check_fields(cfg: DictConfig, table: dict[str, Field]) -> None:
    """Every field of ``table`` present in ``cfg`` satisfies its rule."""
    for name, rule in table.items():
        value = OmegaConf.select(cfg, name, default="<absent>")
        if value == "<absent>":
            continue
        if OmegaConf.is_config(value):
            value = OmegaConf.to_container(value)
        check(rule.ok(value), name, value, rule.allowed)


def check_scenario(env: DictConfig) -> None:
    """The environment's own validation of the scenario fields, as a :class:`ConfigError`."""
    try:
        validate_scenario(**scenario_fields(env))
    except (TypeError, ValueError) as err:
        raise ConfigError(f"invalid config: env.{err}") from None


def resolve_device(name: str) -> torch.device:
    """``cpu`` | ``cuda`` | ``cuda:K`` | ``auto`` (cuda when available) -> ``torch.device``."""
    check(FIELDS["device"].ok(name), "device", name, FIELDS["device"].allowed)
    if name == "auto":
        return torch.device("cuda" if torch.cuda.is_available() else "cpu")
    if name.startswith("cuda") and not torch.cuda.is_available():
        raise ConfigError(f"invalid config: device={name!r}; CUDA is not available on this "
                          "machine (allowed here: cpu | auto)")
    if name.startswith("cuda:") and int(name[5:]) >= torch.cuda.device_count():
        n = torch.cuda.device_count()
        raise ConfigError(f"invalid config: device={name!r}; this machine has {n} CUDA "
                          f"device(s) (allowed here: cpu | auto | cuda | cuda:0..{n - 1})")
    return torch.device(name)


def _check_heads(cfg: DictConfig) -> None:
    algo = cfg.algo
    check(algo.hidden % algo.heads == 0, "algo.heads", algo.heads,
          f"a divisor of algo.hidden={algo.hidden}")


def _check_epsilon(cfg: DictConfig) -> None:
    ex = cfg.explore
    check(ex.eps_end <= ex.eps_init, "explore.eps_end", ex.eps_end,
          f"a number <= explore.eps_init={ex.eps_init}")


def _check_sequences(cfg: DictConfig) -> None:
    """``replay.seq_len > 1`` (ergn_lstm): runs must fit the batch, one collector batch of one
    world (where stored runs are cut) and an episode; they need uniform slices and one-step TD."""
    replay, seq_len = cfg.replay, cfg.replay.seq_len
    if seq_len == 1 or cfg.algo.name != "ergn_lstm":
        return
    check(replay.batch_size % seq_len == 0, "replay.seq_len", seq_len,
          f"a divisor of replay.batch_size={replay.batch_size}")
    steps = -(-cfg.loop.frames_per_batch // cfg.env.batch)  # steps per world per batch
    limit = min(steps, cfg.env.max_steps) - replay.burn_in
    check(seq_len <= limit, "replay.seq_len", seq_len,
          f"an integer in [1, {limit}] (steps per world in one collector batch = "
          "loop.frames_per_batch / env.batch, and env.max_steps, minus replay.burn_in)")
    check(replay.sampler == "uniform", "replay.sampler", replay.sampler,
          "uniform when replay.seq_len > 1 (slices are drawn uniformly)")
    check(cfg.td.n_step == 1, "td.n_step", cfg.td.n_step,
          f"1 when replay.seq_len > 1 (n-step returns are built for single transitions; "
          f"seq_len={seq_len})")


def _check_margin(cfg: DictConfig) -> None:
    """The large-margin term learns the frontier guide's actions on single transitions; it is
    a term of the DQN variants' loss (QMIX, VDN and PPO train without it)."""
    if (not OmegaConf.select(cfg, "td.margin_coef", default=0)  # (absent in older configs)
            or cfg.algo.name not in VARIANTS):
        return
    check(cfg.explore.guide == "frontier", "explore.guide", cfg.explore.guide,
          f"frontier when td.margin_coef > 0 (the margin term learns the guide's actions; "
          f"td.margin_coef={cfg.td.margin_coef})")
    check(cfg.replay.seq_len == 1, "replay.seq_len", cfg.replay.seq_len,
          f"1 when td.margin_coef > 0 (td.margin_coef={cfg.td.margin_coef})")


def _check_optional_backends(cfg: DictConfig) -> None:
    if cfg.logger.backend == "tensorboard":
        check(importlib.util.find_spec("tensorboard") is not None, "logger.backend",
              "tensorboard", "csv | wandb | none (tensorboard needs `pip install tensorboard`)")
    if cfg.collector.kind == "ray":
        check(importlib.util.find_spec("ray") is not None, "collector.kind", "ray",
              "sync | multi_sync (ray needs `pip install ergn_rl[ray]`)")
    if cfg.replay.sampler == "prioritized":
        check_prioritized_available()


def check_prioritized_available() -> None:
    """torchrl 0.14.1's C++ extension does not load beside torch 2.13: say so up front."""
    try:
        from torchrl.data import PrioritizedSampler

        PrioritizedSampler(8, alpha=0.6, beta=0.4)
    except Exception as err:  # noqa: BLE001 - the extension raises various errors
        raise ConfigError(
            "invalid config: replay.sampler='prioritized' is unavailable on this install "
            f"(torchrl's segment-tree extension failed to load: {err}); allowed here: uniform"
        ) from None


def _check_value_decomposition(cfg: DictConfig) -> None:
    """``qmix`` / ``vdn`` train on single transitions (``QMixerLoss``; ``td.margin_coef``, a
    term of the DQN family's loss, is unused there)."""
    name = cfg.algo.name
    if name not in VALUE_DECOMPOSITION:
        return
    check(cfg.replay.seq_len == 1, "replay.seq_len", cfg.replay.seq_len,
          f"1 with algo={name} (QMIX / VDN train on single transitions)")


def _check_ppo_minibatches(cfg: DictConfig) -> None:
    """``mappo`` / ``ippo``: every minibatch holds at least one world-step."""
    if cfg.algo.name not in POLICY_GRADIENT:
        return
    k = cfg.algo.ppo.minibatches
    check(k <= cfg.loop.frames_per_batch, "algo.ppo.minibatches", k,
          f"an integer in [1, loop.frames_per_batch={cfg.loop.frames_per_batch}]")


CROSS_CHECKS = (_check_heads, _check_epsilon, _check_sequences, _check_margin,
                _check_value_decomposition, _check_ppo_minibatches, _check_optional_backends)


def validate_config(cfg: DictConfig) -> None:
    """Validate a training config: every field of :data:`FIELDS` (and of the algorithm's
    :data:`ALGO_FIELDS`), the scenario, then the checks that relate fields. Raises
    :class:`ConfigError` naming the first bad field."""
    check_fields(cfg, FIELDS)
    own = ALGO_FIELDS.get(cfg.algo.name, {})
    check_fields(cfg, own)
    check_scenario(cfg.env)
    if cfg.algo.name in BASELINES:
        return
    missing = [name for name in (*FIELDS, *own)
               if OmegaConf.select(cfg, name, default="<absent>") == "<absent>"
               and name.split(".")[0] not in ("collector", "logger", "resume", "overwrite")]
    check(not missing, missing[0] if missing else "", None,
          "a value (is a recipe selected? e.g. recipe=guide_margin)")
    resolve_device(cfg.device)
    for rule in CROSS_CHECKS:
        rule(cfg)


def validate_training_config(cfg: DictConfig) -> None:
    """:func:`validate_config`, and the variant must be one that learns."""
    validate_config(cfg)
    if cfg.algo.scripted:
        raise ConfigError(f"invalid config: algo={cfg.algo.name!r} is a scripted policy with "
                          "nothing to train; evaluate it with "
                          f"`python -m ergn_rl.evaluate algo={cfg.algo.name}`")

"""Validation of the resolved config: every bad value fails here, naming the field and the
allowed range, before an environment, a network or a file is created."""

from __future__ import annotations

from pathlib import Path

import torch
from omegaconf import DictConfig

from ergn_rl.policies.factory import LSTM_CELLS, LSTM_POSITIONS
from ergn_rl.policies.factory import VARIANTS as LEARNED_VARIANTS

SCRIPTED_POLICIES = ("random", "frontier")


def _check(cond: bool, field: str, allowed: str, value) -> None:
    if not cond:
        raise ValueError(f"invalid config: {field}={value!r}; allowed: {allowed}")


def _is_int(x) -> bool:
    return isinstance(x, int) and not isinstance(x, bool)


def _is_num(x) -> bool:
    return isinstance(x, (int, float)) and not isinstance(x, bool)


def resolve_device(name: str) -> torch.device:
    """``cpu`` | ``cuda`` | ``cuda:K`` | ``auto`` (cuda when available) -> ``torch.device``."""
    _check(isinstance(name, str) and (name in ("cpu", "auto") or name.startswith("cuda")),
           "device", "cpu | cuda | cuda:K | auto", name)
    if name == "auto":
        return torch.device("cuda" if torch.cuda.is_available() else "cpu")
    if name.startswith("cuda") and not torch.cuda.is_available():
        raise ValueError(f"invalid config: device={name!r}; CUDA is not available on this machine "
                         "(allowed here: cpu | auto)")
    return torch.device(name)


def validate_algo(algo: DictConfig) -> None:
    name = algo.get("name")
    _check(name in LEARNED_VARIANTS + SCRIPTED_POLICIES, "algo.name",
           " | ".join(LEARNED_VARIANTS + SCRIPTED_POLICIES), name)
    if name in SCRIPTED_POLICIES:
        return
    for field in ("hidden", "gat_layers", "heads", "lstm_hidden", "lstm_layers"):
        v = algo.get(field)
        _check(_is_int(v) and v >= 1, f"algo.{field}", "an integer >= 1", v)
    _check(algo.hidden % algo.heads == 0, "algo.heads", f"a divisor of algo.hidden={algo.hidden}",
           algo.heads)
    q_hidden = list(algo.get("q_hidden") or [])
    _check(all(_is_int(h) and h >= 1 for h in q_hidden), "algo.q_hidden",
           "a list of integers >= 1", q_hidden)
    _check(algo.get("lstm_position") in LSTM_POSITIONS, "algo.lstm_position",
           " | ".join(LSTM_POSITIONS), algo.get("lstm_position"))
    _check(algo.get("lstm_cell", "raw") in LSTM_CELLS, "algo.lstm_cell", " | ".join(LSTM_CELLS),
           algo.get("lstm_cell"))
    _check(isinstance(algo.get("dueling", False), bool), "algo.dueling", "true | false",
           algo.get("dueling"))


def validate_train(train: DictConfig) -> None:
    def positive_int(field, minimum=1):
        v = train.get(field)
        _check(_is_int(v) and v >= minimum, f"train.{field}", f"an integer >= {minimum}", v)

    for field in ("total_frames", "frames_per_batch", "buffer_size", "batch_size",
                  "updates_per_batch", "hard_update_interval", "log_every", "seq_len"):
        positive_int(field)
    for field in ("init_random_frames", "eps_frames", "checkpoint_every", "burn_in"):
        positive_int(field, 0)
    n_step = train.get("n_step", 1)  # runs saved before the field existed are one-step
    _check(_is_int(n_step) and n_step >= 1, "train.n_step", "an integer >= 1", n_step)
    g = train.gamma
    _check(_is_num(g) and 0.0 <= g <= 1.0, "train.gamma", "a number in [0, 1]", g)
    _check(_is_num(train.lr) and train.lr > 0, "train.lr", "a number > 0", train.lr)
    lr_end = train.get("lr_end")
    _check(lr_end is None or (_is_num(lr_end) and lr_end > 0), "train.lr_end",
           "a number > 0 or null", lr_end)
    _check(_is_num(train.weight_decay) and train.weight_decay >= 0, "train.weight_decay",
           "a number >= 0", train.weight_decay)
    mgn = train.max_grad_norm
    _check(mgn is None or (_is_num(mgn) and mgn > 0), "train.max_grad_norm",
           "a number > 0 or null", mgn)
    _check(train.loss in ("l2", "smooth_l1", "l1"), "train.loss", "l2 | smooth_l1 | l1",
           train.loss)
    _check(isinstance(train.double_dqn, bool), "train.double_dqn", "true | false",
           train.double_dqn)
    _check(train.target_update in ("soft", "hard"), "train.target_update", "soft | hard",
           train.target_update)
    _check(_is_num(train.tau) and 0 < train.tau <= 1, "train.tau", "a number in (0, 1]", train.tau)
    _check(_is_num(train.reward_scale) and train.reward_scale > 0, "train.reward_scale",
           "a number > 0", train.reward_scale)
    _check(_is_num(train.team_reward) and 0 <= train.team_reward <= 1, "train.team_reward",
           "a number in [0, 1]", train.team_reward)
    for field in ("rescue_bonus", "partner_bonus", "rescuer_bonus", "strand_penalty",
                  "stranded_bonus"):
        v = train.get(field, 0.0 if field == "stranded_bonus" else None)  # older runs lack it
        _check(_is_num(v) and v >= 0, f"train.{field}", "a number >= 0", v)
    end = train.get("rescuer_bonus_end")
    _check(end is None or (_is_num(end) and end >= 0), "train.rescuer_bonus_end",
           "a number >= 0 or null", end)
    _check(_is_num(train.global_weight) and 0 <= train.global_weight <= 1, "train.global_weight",
           "a number in [0, 1]", train.global_weight)
    _check(train.explore_policy in ("random", "frontier"), "train.explore_policy",
           "random | frontier", train.explore_policy)
    _check(_is_num(train.explore_uniform) and 0 <= train.explore_uniform <= 1,
           "train.explore_uniform", "a number in [0, 1]", train.explore_uniform)
    for field in ("eps_init", "eps_end"):
        v = train.get(field)
        _check(_is_num(v) and 0.0 <= v <= 1.0, f"train.{field}", "a number in [0, 1]", v)
    _check(train.eps_end <= train.eps_init, "train.eps_end",
           f"a number <= train.eps_init={train.eps_init}", train.eps_end)
    _check(train.storage in ("tensor", "memmap"), "train.storage", "tensor | memmap",
           train.storage)
    _check(train.sampler in ("uniform", "prioritized"), "train.sampler", "uniform | prioritized",
           train.sampler)
    _check(train.progress in ("auto", "bar", "lines", "off"), "train.progress",
           "auto | bar | lines | off", train.progress)
    if train.sampler == "prioritized":
        check_prioritized_available()


def check_prioritized_available() -> None:
    """torchrl 0.14.1's C++ extension does not load beside torch 2.13: say so up front."""
    try:
        from torchrl.data import PrioritizedSampler

        PrioritizedSampler(8, alpha=0.6, beta=0.4)
    except Exception as err:  # noqa: BLE001 - the extension raises various errors
        raise ValueError(
            "invalid config: train.sampler='prioritized' is unavailable on this install "
            f"(torchrl's segment-tree extension failed to load: {err}); allowed here: uniform"
        ) from None


def validate_env_fields(env: DictConfig) -> None:
    """Only `batch` is ours; the scenario fields are validated by UAVExplorationEnv itself."""
    _check(_is_int(env.get("batch")) and env.batch >= 1, "env.batch", "an integer >= 1",
           env.get("batch"))


def validate_sequences(cfg: DictConfig) -> None:
    """``train.seq_len > 1`` (recurrent variants): slices must fit the batch, one collector
    batch of one world (where stored runs are cut) and an episode."""
    seq_len = cfg.train.seq_len
    if seq_len == 1 or cfg.algo.get("scripted") or cfg.algo.name != "ergn_lstm":
        return
    train = cfg.train
    _check(train.batch_size % seq_len == 0, "train.seq_len",
           f"a divisor of train.batch_size={train.batch_size}", seq_len)
    steps = -(-train.frames_per_batch // cfg.env.batch)  # steps per world per collector batch
    limit = min(steps, cfg.env.max_steps) - train.burn_in
    _check(seq_len <= limit, "train.seq_len",
           f"an integer in [1, {limit}] (steps per world in one collector batch = "
           "train.frames_per_batch / env.batch, and env.max_steps, minus train.burn_in)",
           seq_len)
    _check(train.sampler == "uniform", "train.sampler",
           "uniform when train.seq_len > 1 (slices are drawn uniformly)", train.sampler)
    _check(train.get("n_step", 1) == 1, "train.n_step",
           f"1 when train.seq_len > 1 (n-step returns are built for single transitions; "
           f"seq_len={seq_len})", train.get("n_step"))


def validate_config(cfg: DictConfig) -> None:
    """Validate everything the trainer reads; raises ``ValueError`` naming the field."""
    _check(_is_int(cfg.seed) and cfg.seed >= 0, "seed", "an integer >= 0", cfg.seed)
    _check(_is_int(cfg.get("threads", 0)) and cfg.get("threads", 0) >= 0, "threads",
           "an integer >= 0", cfg.get("threads"))
    resolve_device(cfg.device)
    validate_algo(cfg.algo)
    validate_train(cfg.train)
    validate_env_fields(cfg.env)
    validate_sequences(cfg)
    _check(cfg.collector.kind in ("sync", "multi_sync"), "collector.kind", "sync | multi_sync",
           cfg.collector.kind)
    _check(_is_int(cfg.collector.workers) and cfg.collector.workers >= 1, "collector.workers",
           "an integer >= 1", cfg.collector.workers)
    _check(cfg.logger.backend in ("csv", "wandb", "tensorboard", "none"), "logger.backend",
           "csv | wandb | tensorboard | none", cfg.logger.backend)
    if cfg.logger.backend == "tensorboard":
        import importlib.util

        _check(importlib.util.find_spec("tensorboard") is not None, "logger.backend",
               "csv | wandb | none (tensorboard needs `pip install tensorboard`)", "tensorboard")
    if cfg.logger.backend == "wandb":
        _check(cfg.logger.get("mode", "offline") in ("offline", "online", "disabled"),
               "logger.mode", "offline | online | disabled", cfg.logger.get("mode"))
    _check(_is_int(cfg.eval.episodes) and cfg.eval.episodes >= 0, "eval.episodes",
           "an integer >= 0", cfg.eval.episodes)


def apply_cli_overrides(base: DictConfig, composed: DictConfig, overrides: list[str],
                        skip: tuple[str, ...] = ()) -> DictConfig:
    """Copy onto ``base`` (e.g. a checkpoint's config) the values of ``composed`` (this
    command's config) at every key the command line set explicitly, e.g. ``env.uavs=20``.

    ``overrides`` is Hydra's ``HydraConfig.get().overrides.task``; keys in ``skip`` and the
    ``hydra`` node are left alone.
    """
    from omegaconf import OmegaConf

    out = base.copy()
    OmegaConf.set_struct(out, False)
    for item in overrides:
        key = item.split("=", 1)[0].lstrip("+~")
        if key.startswith("hydra") or key.split(".")[0] in skip:
            continue
        OmegaConf.update(out, key, OmegaConf.select(composed, key), merge=False)
    return out


CONF_DIR = Path(__file__).resolve().parents[2] / "conf"


def compose_config(overrides: list[str] = (), config_name: str = "config") -> DictConfig:
    """The config ``python -m ergn_rl.train <overrides>`` would build, composed in-process
    (for notebooks, benchmarks and tests). Needs the repository's ``conf/`` (editable install)."""
    from hydra import compose, initialize_config_dir

    with initialize_config_dir(config_dir=str(CONF_DIR), version_base="1.3"):
        return compose(config_name=config_name, overrides=list(overrides))

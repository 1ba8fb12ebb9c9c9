"""Checkpoints: written atomically, loaded safely, versioned, upgraded in one place.

A checkpoint is a plain dict of tensors, numbers and strings, so it loads with
``torch.load(path, weights_only=True)``. It is written to ``<name>.tmp`` first and renamed over
the target (``os.replace`` is atomic on POSIX): an interrupted save never damages the last good
one. A *slim* checkpoint (``policy.pt`` in ``docs/results/``) keeps only the first four keys.

| key              | content                                                         |
|------------------|-----------------------------------------------------------------|
| ``format_version`` | :data:`FORMAT_VERSION`                                          |
| ``config``         | the resolved training config as YAML text                       |
| ``value_net``      | the greedy policy's network ``state_dict`` (Q net, or PPO actor) |
| ``counters``       | frames, updates, iteration, episodes                            |
| ``loss``           | the loss's ``state_dict()`` (online and target networks; QMIX's  |
|                  | mixer; PPO's critic and value normaliser)                       |
| ``optimizer``      | Adam ``state_dict``                                             |
| ``epsilon``        | exploration epsilon when saved (NaN for PPO)                    |
| ``rng``            | torch CPU (and CUDA) RNG states, Python's and NumPy's           |
| ``loop_state``     | exact resume only: worlds, collector carrier, target updater   |
| ``replay``         | exact resume only: the replay dump's folder in ``checkpoints/`` |
| ``train_seconds``  | training time of the run so far                                 |

Versions: 1 had one flat ``train:`` config block; 2 (this one) has the ``loop``, ``optim``,
``replay``, ``explore``, ``td`` and ``reward`` groups, ``recipe_name``, and the observation
switches. :func:`upgrade` turns any older checkpoint into the current layout; everything else
reads fields directly.
"""

from __future__ import annotations

import ast
import os
import pickle
import random
import time
import zipfile
from pathlib import Path

import numpy as np
import torch
import yaml
from omegaconf import DictConfig, OmegaConf

FORMAT_VERSION = 2

#: version 1's flat ``train.<old>`` -> version 2's ``<group>.<new>``
_V1_TRAIN_FIELDS = {
    "total_frames": "loop.total_frames", "frames_per_batch": "loop.frames_per_batch",
    "init_random_frames": "loop.init_random_frames",
    "updates_per_batch": "loop.updates_per_batch",
    "checkpoint_every": "loop.checkpoint_every", "log_every": "loop.log_every",
    "progress": "loop.progress", "lr": "optim.lr", "max_grad_norm": "optim.max_grad_norm",
    "buffer_size": "replay.buffer_size", "storage": "replay.storage",
    "sampler": "replay.sampler", "batch_size": "replay.batch_size", "seq_len": "replay.seq_len",
    "burn_in": "replay.burn_in", "eps_init": "explore.eps_init", "eps_end": "explore.eps_end",
    "eps_frames": "explore.eps_frames", "explore_policy": "explore.guide",
    "explore_uniform": "explore.guide_uniform", "gamma": "td.gamma", "n_step": "td.n_step",
    "double_dqn": "td.double_dqn", "loss": "td.loss", "target_update": "td.target_update",
    "tau": "td.tau", "hard_update_interval": "td.hard_update_interval",
    "reward_scale": "reward.scale", "team_reward": "reward.team",
    "rescuer_bonus": "reward.rescuer_bonus", "stranded_bonus": "reward.stranded_bonus",
}
#: fields added after a run may have been saved, with the value that reproduces older runs
_ADDED_DEFAULTS = {
    "td.n_step": 1, "reward.stranded_bonus": 0.0, "replay.buffer_gb": None,
    "env.beacon_radius": 0, "env.position_bits": None, "env.frontier_sensors": True,
    "env.near_offsets": True, "algo.lstm_cell": "raw", "algo.dueling": False,
    "recipe_name": "unnamed", "td.margin_coef": 0.0, "td.margin": 0.8,
    "loop.exact_resume": False, "speed.fused_adam": False,
    "speed.fast_kernels": False, "speed.autocast": None, "eval.seed": None,
    "env.unexplored_beacon_radius": 0,
}


class CheckpointError(ValueError):
    """A file that is missing or is not a readable ergn_rl checkpoint."""


class CheckpointWriteError(CheckpointError):
    """A checkpoint could not be written (disk full, no permission...); the previous one at
    that path is untouched."""


#: fault injection for the chaos tests: seconds to wait between writing a checkpoint's
#: temporary file and renaming it (so a test can kill the process in the middle of a save)
SLOW_SAVE_ENV = "ERGN_RL_TEST_SLOW_CHECKPOINT"


def save_checkpoint(path: str | Path, payload: dict) -> Path:
    """Write ``payload`` (plus the format version) atomically to ``path``. A failed write
    (``OSError``) removes the partial file and raises :class:`CheckpointWriteError` naming
    ``path``; whatever was at ``path`` before is left as it was."""
    path = Path(path)
    tmp = path.with_name(path.name + ".tmp")
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        with open(tmp, "wb") as fh:
            torch.save({**payload, "format_version": FORMAT_VERSION}, fh)
            fh.flush()
            os.fsync(fh.fileno())
        pause_for_tests()
        os.replace(tmp, path)
    except OSError as err:
        tmp.unlink(missing_ok=True)
        raise CheckpointWriteError(write_error(path, err)) from err
    return path


def write_error(path: Path, err: OSError) -> str:
    """One line for a failed write: the path, the system's reason, what was kept."""
    return (f"could not write checkpoint {path}: {err.strerror or err}; the previous "
            "checkpoint there (if any) is kept")


def pause_for_tests() -> None:
    delay = os.environ.get(SLOW_SAVE_ENV)
    if delay:
        time.sleep(float(delay))


def resolve_checkpoint_path(path: str | Path) -> Path:
    """Accept a ``.pt`` file or a run directory (then ``checkpoints/last.pt`` inside it)."""
    path = Path(path).expanduser()
    if path.is_dir():
        path = path / "checkpoints" / "last.pt"
    if not path.is_file():
        raise CheckpointError(f"checkpoint not found: {path}")
    return path


def load_checkpoint(path: str | Path, map_location="cpu") -> dict:
    """Load (``weights_only=True``: no code runs from the file) and :func:`upgrade` a
    checkpoint; a truncated or foreign file raises :class:`CheckpointError` naming it."""
    path = resolve_checkpoint_path(path)
    try:
        ckpt = torch.load(path, map_location=map_location, weights_only=True)
    except (RuntimeError, EOFError, OSError, pickle.UnpicklingError, zipfile.BadZipFile,
            AttributeError, ValueError, KeyError, IndexError) as err:
        raise CheckpointError(f"not an ergn_rl checkpoint (corrupt or truncated): {path}") \
            from err
    if not isinstance(ckpt, dict) or not {"config", "value_net"} <= set(ckpt):
        raise CheckpointError(f"not an ergn_rl checkpoint (corrupt or truncated): {path}")
    return upgrade(ckpt, path)


def upgrade(ckpt: dict, path: str | Path = "<memory>") -> dict:
    """Bring a checkpoint of any earlier format to :data:`FORMAT_VERSION` (a new dict): the
    config is regrouped and every field added since is filled with the value that reproduces
    the older run (e.g. ``td.n_step=1``, ``env.frontier_sensors=true``)."""
    version = ckpt.get("format_version")
    if version not in range(1, FORMAT_VERSION + 1):
        raise CheckpointError(f"unsupported checkpoint format {version!r} (this ergn_rl reads "
                              f"1 to {FORMAT_VERSION}): {path}")
    config = yaml.safe_load(ckpt["config"])
    if version == 1:
        config = _regroup_v1(config)
    for dotted, value in _ADDED_DEFAULTS.items():
        node, leaf = _parent(config, dotted)
        node.setdefault(leaf, value)
    out = {**ckpt, "config": yaml.safe_dump(config, sort_keys=False),
           "format_version": FORMAT_VERSION}
    out.setdefault("train_seconds", 0.0)
    return out


def _regroup_v1(config: dict) -> dict:
    """Version 1's flat ``train:`` block into the groups (knobs since removed are dropped)."""
    train = config.pop("train", {}) or {}
    for old, new in _V1_TRAIN_FIELDS.items():
        if old in train:
            node, leaf = _parent(config, new)
            node[leaf] = train[old]
    return config


def _parent(config: dict, dotted: str) -> tuple[dict, str]:
    *path, leaf = dotted.split(".")
    node = config
    for key in path:
        node = node.setdefault(key, {})
    return node, leaf


def config_of(ckpt: dict) -> DictConfig:
    """The resolved config a (loaded, upgraded) checkpoint was trained with."""
    return OmegaConf.create(ckpt["config"])


def rng_state() -> dict:
    """torch's CPU (and CUDA) generators, Python's ``random`` and NumPy's global state, as
    tensors and plain values (so the checkpoint still loads with ``weights_only=True``)."""
    kind, keys, pos, has_gauss, gauss = np.random.get_state()
    state = {"torch": torch.get_rng_state(), "python": repr(random.getstate()),
             "numpy": {"kind": kind, "keys": torch.from_numpy(keys.astype(np.int64)),
                       "pos": int(pos), "has_gauss": int(has_gauss), "gauss": float(gauss)}}
    if torch.cuda.is_initialized():  # (a CPU run on a GPU machine creates no CUDA context)
        state["cuda"] = torch.cuda.get_rng_state_all()
    return state


def set_rng_state(state: dict) -> None:
    """Restore :func:`rng_state`; CUDA states only for the devices this machine has (a run
    saved on more GPUs, or on none, resumes too)."""
    torch.set_rng_state(state["torch"])
    if "cuda" in state and torch.cuda.is_available():
        for index, cuda_state in enumerate(state["cuda"][: torch.cuda.device_count()]):
            torch.cuda.set_rng_state(cuda_state, index)
    if "python" in state:  # (absent in checkpoints saved before they were recorded)
        random.setstate(ast.literal_eval(state["python"]))
    if "numpy" in state:
        n = state["numpy"]
        np.random.set_state((n["kind"], n["keys"].numpy().astype(np.uint32), n["pos"],
                             n["has_gauss"], n["gauss"]))


SLIM_KEYS = ("config", "value_net", "counters")


def slim(src: str | Path, dst: str | Path) -> Path:
    """Save the policy part of ``src`` (config, weights, counters) as ``dst``: what
    ``docs/results/`` keeps of each run (no optimizer, no target network)."""
    ckpt = load_checkpoint(src)
    return save_checkpoint(dst, {k: ckpt[k] for k in SLIM_KEYS})


if __name__ == "__main__":  # python -m ergn_rl.policies.checkpoint slim SRC DST
    import sys

    if len(sys.argv) != 4 or sys.argv[1] != "slim":
        raise SystemExit("usage: python -m ergn_rl.policies.checkpoint slim SRC.pt DST.pt")
    slim(sys.argv[2], sys.argv[3])

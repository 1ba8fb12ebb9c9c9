"""Exact resume: what a run holds beyond its weights, saved with ``last.pt`` and put back.

With ``loop.exact_resume=true`` (and ``collector=sync``) ``checkpoints/last.pt`` also holds the
loop's state, and the replay buffer is dumped beside it, so a run killed at any moment and
resumed continues as if it had never stopped (``metrics.csv`` and the weights bit for bit, on
CPU with ``threads=1``):

| saved                                  | where (in ``checkpoints/``)            |
|----------------------------------------|----------------------------------------|
| the replay buffer: storage, cursor,    | ``replay_<frames>/``, by TorchRL's      |
| sampler                                | ``ReplayBuffer.dumps`` (``loads`` back) |
| every world's state, the env generator | ``last.pt["loop_state"]["env"]``       |
| the collector's carrier (next          | ``["carrier"]``, ``["traj_pool"]``     |
| observation, LSTM state, episode sums, |                                        |
| trajectory ids), trajectory counter    |                                        |
| the target updater's progress          | ``["target_updater"]``                 |
| torch's, Python's and NumPy's RNGs     | ``last.pt["rng"]``, set last           |

The exploration module's state is its epsilon, a function of the frame count, and n-step
returns are built inside each collector batch, so no transition is pending between batches.
The replay directory is written under a temporary name and renamed before ``last.pt`` names
it; directories that ``last.pt`` does not name are removed only after it is in place, so a
kill during a checkpoint leaves the previous pair intact.
"""

from __future__ import annotations

import logging
import os
import shutil
from pathlib import Path

from omegaconf import DictConfig, OmegaConf
from tensordict import TensorDict

from ergn_rl.config import ConfigError
from ergn_rl.policies.checkpoint import (
    CheckpointError,
    CheckpointWriteError,
    load_checkpoint,
    pause_for_tests,
    write_error,
)

log = logging.getLogger("ergn_rl")

REPLAY_PREFIX = "replay_"


def base_env(env):
    """The ``UAVExplorationEnv`` under a ``TransformedEnv`` (or the env itself)."""
    return getattr(env, "base_env", env)


def capture(collector, target_updater=None) -> dict:
    """The loop's state after a collector batch (see the module's table)."""
    state = {"env": base_env(collector.env).world_state(),
             "carrier": collector._carrier.cpu().clone().to_dict(),
             "traj_pool": collector._traj_pool.state_dict()}
    if target_updater is not None:  # (on-policy algorithms have none)
        state["target_updater"] = target_updater.state_dict()
    return state


def restore(state: dict, collector, target_updater=None) -> None:
    """Put a :func:`capture` back into a freshly built collector and target updater."""
    base_env(collector.env).load_world_state(state["env"])
    carrier = collector._carrier  # (the saved one also holds the last actions: rewritten
    keys = list(carrier.keys(True, True))  # by the policy before anything reads them)
    saved = TensorDict(state["carrier"], batch_size=carrier.batch_size)
    missing = set(keys) - set(saved.keys(True, True))
    if missing:
        raise ValueError(f"the saved collector state lacks {sorted(missing)[:3]}")
    saved = saved.select(*keys)
    carrier.update(saved.to(carrier.device) if carrier.device is not None else saved)
    collector._traj_pool.load_state_dict(state["traj_pool"])
    if target_updater is not None:
        target_updater.load_state_dict(state["target_updater"])


#: fields the saved worlds and replay buffer depend on: fixed for an exact resume
EXACT_RESUME_FIXED = ("env", "replay.buffer_size", "replay.buffer_gb", "replay.storage",
                      "replay.seq_len", "replay.burn_in")


def check_same_data(saved: DictConfig, cfg: DictConfig) -> None:
    """Refuse an exact resume whose command changes a field the saved state depends on."""
    for name in EXACT_RESUME_FIXED:
        before, after = OmegaConf.select(saved, name), OmegaConf.select(cfg, name)
        if name == "env":
            diff = [k for k in after if before.get(k) != after.get(k)]
            if not diff:
                continue
            name, before, after = f"env.{diff[0]}", before.get(diff[0]), after.get(diff[0])
        elif before == after:
            continue
        raise ConfigError(f"invalid config: {name}={after!r} cannot change on an exact resume "
                          f"(the checkpoint's worlds and replay buffer have {before!r}); "
                          "allowed: the checkpoint's value, or loop.exact_resume=false")


def save_replay(buffer, ckpt_dir: Path, frames: int) -> str:
    """Dump ``buffer`` to ``ckpt_dir/replay_<frames>/`` (via a temporary name); returns the
    directory's name, for the checkpoint to record."""
    name = f"{REPLAY_PREFIX}{frames:09d}"
    final, tmp = ckpt_dir / name, ckpt_dir / f"{name}.tmp"
    try:
        for stale in (tmp, final):
            shutil.rmtree(stale, ignore_errors=True)
        ckpt_dir.mkdir(parents=True, exist_ok=True)
        buffer.dumps(str(tmp))
        _fsync_tree(tmp)
        pause_for_tests()
        os.replace(tmp, final)
    except OSError as err:
        shutil.rmtree(tmp, ignore_errors=True)
        raise CheckpointWriteError(write_error(final, err)) from err
    return name


def load_replay(buffer, ckpt_dir: Path, name: str) -> None:
    """Fill ``buffer`` (built as the run builds it) from a :func:`save_replay` directory."""
    path = ckpt_dir / name
    if not path.is_dir():
        raise FileNotFoundError(f"replay buffer of the checkpoint not found: {path}")
    buffer.loads(str(path))


def prune_replays(ckpt_dir: Path, keep: str | None) -> None:
    """Remove every replay directory (finished or half-written) but ``keep``."""
    for path in ckpt_dir.glob(f"{REPLAY_PREFIX}*"):
        if path.name != keep and path.is_dir():
            shutil.rmtree(path, ignore_errors=True)


def resumable(run_dir: Path) -> bool:
    """Whether ``run_dir/checkpoints/last.pt`` resumes exactly: it holds the loop's state, and
    the replay dump it names (if any: on-policy algorithms keep none) is beside it."""
    ckpt_dir = Path(run_dir) / "checkpoints"
    last = ckpt_dir / "last.pt"
    if not last.is_file():
        return False
    try:
        ckpt = load_checkpoint(last)
    except CheckpointError:  # a foreign or truncated file: train from the start
        return False
    replay = ckpt.get("replay")
    return bool(ckpt.get("loop_state")) and (replay is None or (ckpt_dir / replay).is_dir())


def _fsync_tree(root: Path) -> None:
    """Flush a written directory's files to disk (a kill is safe without it; a power cut is
    not)."""
    for path in root.rglob("*"):
        if path.is_file():
            fd = os.open(path, os.O_RDONLY)
            try:
                os.fsync(fd)
            finally:
                os.close(fd)


__all__ = ["capture", "restore", "check_same_data", "save_replay", "load_replay", "prune_replays",
           "resumable", "base_env"]

"""Exclusive run directories: one process writes into a run directory at a time.

:func:`exclusive_run_dir` holds an ``fcntl.flock`` on ``RUN/.lock`` for the whole run and writes
the holder (pid, host, start time) into that file. Another process aimed at the directory is
refused with one line naming the holder, and so is a directory that already holds a run
(``metrics.csv``, ``config.yaml`` or ``checkpoints/``) unless the command resumes it or sets
``overwrite=true``, which first moves the old run aside to ``RUN.replaced-<time>``. A refusal
writes nothing into the directory. The OS drops the lock when the process ends, however it
ends, so there is never a stale lock to clear; the small ``.lock`` file stays.

The lock is re-entrant within a process: ``python -m ergn_rl.train`` claims the directories
before Hydra writes into them (:func:`claim_for_command`) and :func:`ergn_rl.training.train`
claims its run directory again, as any programmatic caller does.
"""

from __future__ import annotations

import contextlib
import fcntl
import json
import os
import socket
import time
from collections.abc import Iterator
from pathlib import Path

from omegaconf import DictConfig

from ergn_rl.config import ConfigError
from ergn_rl.policies.checkpoint import CheckpointError, resolve_checkpoint_path

LOCK_NAME = ".lock"
#: what makes a directory hold a run
RUN_MARKERS = ("metrics.csv", "config.yaml", "checkpoints")

_held: dict[str, list[int]] = {}  # realpath -> [fd, depth]: the locks this process holds


class RunDirError(ValueError):
    """A run directory that this command may not write into (a user error: one line)."""


def holds_run(path: str | Path) -> list[str]:
    """The run files present in ``path`` (empty: no run there)."""
    return [name for name in RUN_MARKERS if (Path(path) / name).exists()]


def holder(path: str | Path) -> str:
    """``pid P on HOST (since TIME)``, from the lock file of ``path``."""
    try:
        info = json.loads((Path(path) / LOCK_NAME).read_text())
        return f"pid {info['pid']} on {info['host']} (since {info['since']})"
    except (OSError, ValueError, KeyError, TypeError):
        return "another process (holder not yet recorded)"


def resume_target(resume: str) -> Path:
    """The run directory that ``resume=PATH`` writes into (the checkpoint's run)."""
    try:
        return resolve_checkpoint_path(resume).parent.parent
    except CheckpointError as err:
        raise ConfigError(f"invalid config: resume={resume!r}: {err}; allowed: a checkpoint "
                          "(.pt) or a run directory with checkpoints/last.pt") from None


@contextlib.contextmanager
def exclusive_run_dir(run_dir: str | Path, resume: bool = False,
                      overwrite: bool = False) -> Iterator[Path]:
    """Hold ``run_dir`` for the block (see the module's docstring). ``resume``: the command
    continues the run there; ``overwrite``: move an old run aside first."""
    key = os.path.realpath(run_dir)
    if key in _held:  # this process holds it already (claimed by the entry point)
        _held[key][1] += 1
    else:
        _held[key] = [_acquire(Path(run_dir), resume, overwrite), 1]
    try:
        yield Path(run_dir)
    finally:
        _held[key][1] -= 1
        if not _held[key][1]:
            os.close(_held.pop(key)[0])


def _acquire(path: Path, resume: bool, overwrite: bool) -> int:
    """Lock ``path`` (refusing as the module's docstring says) and record this process."""
    if resume and overwrite:
        raise ConfigError("invalid config: overwrite=true; allowed: false with resume= "
                          "(a resumed run continues in its own directory)")
    fd = _lock_existing(path)
    try:
        found = holds_run(path)
        if found and not resume:
            if not overwrite:
                raise RunDirError(
                    f"run directory {path} already holds a run ({', '.join(found)}); continue "
                    f"it with resume={path}, or move it aside with overwrite=true")
            _move_aside(path)  # (with its lock file, which ``fd`` keeps locked meanwhile)
            if fd is not None:
                os.close(fd)
            fd = None
        if fd is None:
            path.mkdir(parents=True, exist_ok=True)
            fd = os.open(path / LOCK_NAME, os.O_RDWR | os.O_CREAT | os.O_CLOEXEC, 0o644)
            _flock(fd, path)
        _record(fd)
    except BaseException:
        if fd is not None:
            os.close(fd)
        raise
    return fd


def _lock_existing(path: Path) -> int | None:
    """Lock ``path``'s existing lock file (None when there is none); refuse when it is held."""
    try:
        fd = os.open(path / LOCK_NAME, os.O_RDWR | os.O_CLOEXEC)
    except FileNotFoundError:
        return None
    try:
        _flock(fd, path)
    except RunDirError:
        os.close(fd)
        raise
    return fd


def _flock(fd: int, path: Path) -> None:
    try:
        fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except BlockingIOError:
        raise RunDirError(f"run directory {path} is in use by {holder(path)}") from None


def _record(fd: int) -> None:
    info = {"pid": os.getpid(), "host": socket.gethostname(),
            "since": time.strftime("%Y-%m-%d %H:%M:%S")}
    os.ftruncate(fd, 0)
    os.pwrite(fd, json.dumps(info).encode() + b"\n", 0)


def _move_aside(path: Path) -> Path:
    """Rename ``path`` to a free ``PATH.replaced-<time>[-k]``; nothing saved is lost."""
    stamp = time.strftime("%Y-%m-%d_%H-%M-%S")
    aside, k = path.with_name(f"{path.name}.replaced-{stamp}"), 1
    while aside.exists():
        aside, k = path.with_name(f"{path.name}.replaced-{stamp}-{k}"), k + 1
    path.rename(aside)
    return aside


def claim_for_command(cfg: DictConfig, hydra_dir: str | Path) -> contextlib.ExitStack:
    """Claim the directories one ``python -m ergn_rl.train`` writes into, before Hydra writes:
    the run's own (``resume``'s run, else ``hydra_dir``), then Hydra's ``hydra_dir`` (its
    ``.hydra/`` and log) when that differs. Returns the held locks; close to release."""
    resume, overwrite = bool(cfg.get("resume")), bool(cfg.get("overwrite"))
    target = resume_target(cfg.resume) if resume else Path(hydra_dir)
    stack = contextlib.ExitStack()
    try:
        stack.enter_context(exclusive_run_dir(target, resume, overwrite))
        if os.path.realpath(target) != os.path.realpath(hydra_dir):
            stack.enter_context(exclusive_run_dir(hydra_dir))
    except BaseException:
        stack.close()
        raise
    return stack

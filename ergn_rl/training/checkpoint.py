"""Checkpoints that survive crashes and load safely.

A checkpoint is a plain dict of tensors, numbers and strings, so it loads with
``torch.load(path, weights_only=True)``. It is written to ``<name>.tmp`` first and then renamed
over the target (``os.replace`` is atomic on POSIX): an interrupted save never damages the last
good checkpoint.

| key          | content                                                         |
|--------------|-----------------------------------------------------------------|
| ``config``     | the resolved config as YAML text                                |
| ``value_net``  | online network ``state_dict``                                   |
| ``loss``       | ``DQNLoss.state_dict()`` (online and target parameters)         |
| ``optimizer``  | Adam ``state_dict``                                             |
| ``epsilon``    | current exploration epsilon                                     |
| ``counters``   | frames, updates, iterations, episodes                           |
| ``rng``        | torch CPU RNG state (and CUDA's when present)                   |
"""

from __future__ import annotations

import os
from pathlib import Path

import torch
from omegaconf import DictConfig, OmegaConf

FORMAT_VERSION = 1


def save_checkpoint(path: str | Path, payload: dict) -> Path:
    """Write ``payload`` atomically to ``path`` (temporary file, fsync, rename)."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(path.name + ".tmp")
    with open(tmp, "wb") as fh:
        torch.save({"format_version": FORMAT_VERSION, **payload}, fh)
        fh.flush()
        os.fsync(fh.fileno())
    os.replace(tmp, path)
    return path


def resolve_checkpoint_path(path: str | Path) -> Path:
    """Accept a ``.pt`` file or a run directory (then ``checkpoints/last.pt`` inside it)."""
    path = Path(path).expanduser()
    if path.is_dir():
        path = path / "checkpoints" / "last.pt"
    if not path.is_file():
        raise FileNotFoundError(f"checkpoint not found: {path}")
    return path


def load_checkpoint(path: str | Path, map_location="cpu") -> dict:
    """Load a checkpoint with ``weights_only=True`` (no arbitrary code from the file)."""
    ckpt = torch.load(resolve_checkpoint_path(path), map_location=map_location, weights_only=True)
    if ckpt.get("format_version") != FORMAT_VERSION:
        raise ValueError(f"unsupported checkpoint format {ckpt.get('format_version')!r} "
                         f"(expected {FORMAT_VERSION})")
    return ckpt


def config_of(ckpt: dict) -> DictConfig:
    """The resolved config a checkpoint was trained with."""
    return OmegaConf.create(ckpt["config"])


def rng_state() -> dict:
    state = {"torch": torch.get_rng_state()}
    if torch.cuda.is_available():
        state["cuda"] = torch.cuda.get_rng_state_all()
    return state


def set_rng_state(state: dict) -> None:
    torch.set_rng_state(state["torch"])
    if "cuda" in state and torch.cuda.is_available():
        torch.cuda.set_rng_state_all(state["cuda"])

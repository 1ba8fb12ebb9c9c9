"""What a search needs, checked before any work (:func:`ergn_rl.training.search.plan_search`)."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path


@dataclass(frozen=True)
class SearchPlan:
    """Everything a search needs: the sweep folder, the space and its distributions, the
    study's size and the trials' validation (the fields of `conf/search.yaml`)."""

    sweep_dir: Path
    space: str
    base: tuple[str, ...]           # the space's fixed overrides, then the command line's
    texts: dict                     # field -> distribution as written
    distributions: dict             # field -> optuna distribution
    n_trials: int
    jobs: int
    threads: int
    sampler_seed: int
    seed_offset: int
    val_episodes: int
    val_seed: int
    keep_replay: bool
    report_only: bool
    device: str
    keep_copy: Path | None = None   # a copy of the study outside the sweep folder (keep_copy)

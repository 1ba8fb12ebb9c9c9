"""Where the Hydra configs live, and composing them in-process.

The configs are the repository's top-level ``conf/``; a built wheel ships the same files inside
the package as ``ergn_rl/conf/`` (``pyproject.toml`` maps one onto the other), so the entry
points find them from any directory, installed or not. Importing it registers the ``run_stamp``
resolver of the default run directory (``conf/config.yaml``'s ``hydra.run.dir``).
"""

from __future__ import annotations

import functools
import os
import secrets
import time
from pathlib import Path

from omegaconf import DictConfig, OmegaConf

_PACKAGE = Path(__file__).resolve().parents[1]


@functools.cache
def run_stamp() -> str:
    """This process's default run-directory name, e.g. ``2026-12-12_16-00-00_4242-a3f9``: the
    start time, the pid and a random suffix, so runs launched in the same second (on one host or
    several) get different folders; the same at every call, so every resolution agrees."""
    return f"{time.strftime('%Y-%m-%d_%H-%M-%S')}_{os.getpid()}-{secrets.token_hex(2)}"


OmegaConf.register_new_resolver("run_stamp", run_stamp, replace=True)


def conf_dir() -> Path:
    """The config directory: ``ergn_rl/conf`` in an installed wheel, else the checkout's
    ``conf/``."""
    for candidate in (_PACKAGE / "conf", _PACKAGE.parent / "conf"):
        if (candidate / "config.yaml").is_file():
            return candidate
    raise FileNotFoundError(f"ergn_rl's configs are missing (looked in {_PACKAGE / 'conf'} and "
                            f"{_PACKAGE.parent / 'conf'}); reinstall the package")


def group_options(group: str) -> list[str]:
    """The options of a config group, e.g. ``group_options("recipe")``."""
    return sorted(p.stem for p in (conf_dir() / group).glob("*.yaml"))


def compose_config(overrides: list[str] = (), config_name: str = "config",
                   hydra: bool = False) -> DictConfig:
    """The config ``python -m ergn_rl.train <overrides>`` would build, composed in-process
    (for notebooks, benchmarks and tests); ``hydra=True`` keeps the ``hydra`` node.

    Example:
        >>> cfg = compose_config(["algo=dgn", "recipe=paper"])
        >>> cfg.algo.name, cfg.recipe_name, cfg.td.n_step
        ('dgn', 'paper', 1)
    """
    from hydra import compose, initialize_config_dir

    with initialize_config_dir(config_dir=str(conf_dir()), version_base="1.3"):
        return compose(config_name=config_name, overrides=list(overrides),
                       return_hydra_config=hydra)


def apply_cli_overrides(base: DictConfig, composed: DictConfig, overrides: list[str],
                        skip: tuple[str, ...] = ()) -> DictConfig:
    """Copy onto ``base`` (e.g. a checkpoint's config) the values of ``composed`` (this
    command's config) at every key the command line set explicitly, e.g. ``env.uavs=20``.

    ``overrides`` is Hydra's ``HydraConfig.get().overrides.task``; keys in ``skip`` and the
    ``hydra`` node are left alone.
    """
    out = base.copy()
    OmegaConf.set_struct(out, False)
    for item in overrides:
        key = item.split("=", 1)[0].lstrip("+~")
        if key.startswith("hydra") or key.split(".")[0] in skip:
            continue
        OmegaConf.update(out, key, OmegaConf.select(composed, key), merge=False)
    return out

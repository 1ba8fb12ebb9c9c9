"""Train a policy: ``python -m ergn_rl.train algo=ergn_lstm env.uavs=10``.

``recipe=paper`` trains with the paper's method; sweeps:
``python -m ergn_rl.train -m algo=dqn,dgn,ergn,ergn_lstm seed=0,1,2``. Every field is in
``conf/`` with its default and a comment; the loop lives in :mod:`ergn_rl.training.loop`.

Before Hydra writes anything, a single run validates its config and claims the directories it
will write into (:func:`claim_run_dir`), so a bad value or a directory in use is refused with
one line and leaves the directory untouched; a sweep's jobs claim theirs as they start.
"""

from __future__ import annotations

import contextlib

import hydra
from hydra.core.hydra_config import HydraConfig
from hydra.types import RunMode
from omegaconf import DictConfig

from ergn_rl.config import ConfigError, validate_training_config
from ergn_rl.config.cli import (
    compose_command,
    hydra_errors_in_one_line,
    run_entry_point,
    single_run,
    user_errors_in_one_line,
)
from ergn_rl.config.compose import conf_dir
from ergn_rl.config.schema import FIELDS, check_fields
from ergn_rl.training.loop import train
from ergn_rl.training.run_dir import claim_for_command


@hydra.main(config_path=str(conf_dir()), config_name="config", version_base="1.3")
@user_errors_in_one_line
def main(cfg: DictConfig) -> float:
    hc = HydraConfig.get()
    if hc.mode == RunMode.MULTIRUN and cfg.get("overwrite"):
        raise ConfigError("invalid config: overwrite=true; allowed: false in a sweep (Hydra "
                          "writes each job's .hydra/ before it starts; use a new "
                          "hydra.sweep.dir)")
    summary = train(cfg, hc.runtime.output_dir, overrides=list(hc.overrides.task))
    # the returned value is what Hydra sweepers optimise: final greedy coverage
    return float(summary.get("eval", {}).get("coverage_final_mean", float("nan")))


def check_command(cfg: DictConfig) -> None:
    """A single run's checks before Hydra writes: the whole config, or with ``resume=`` its
    fields (the saved config with this command's fields is validated when the run starts)."""
    if cfg.get("resume"):
        check_fields(cfg, FIELDS)
    else:
        validate_training_config(cfg)


def claim_run_dir(argv: list[str]) -> contextlib.AbstractContextManager:
    """A single run's config checked (:func:`check_command`) and its run directories held
    (released on exit). Sweeps (``-m``) and Hydra's other flags are left to Hydra: a sweep's
    jobs claim their directories in :func:`~ergn_rl.training.train`."""
    if not single_run(argv):
        return contextlib.nullcontext()
    cfg = compose_command(argv)
    check_command(cfg)
    with hydra_errors_in_one_line():
        run_dir = str(cfg.hydra.run.dir)
    return claim_for_command(cfg, run_dir)


if __name__ == "__main__":
    run_entry_point(main, prepare=claim_run_dir)

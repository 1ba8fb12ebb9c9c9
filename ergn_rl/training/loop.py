"""The training loop, top to bottom (CleanRL-style), the same for every algorithm; the steps are
:class:`~ergn_rl.training.experiment.Experiment`'s methods (with its algorithm part,
:mod:`ergn_rl.training.algorithms`), the parts come from TorchRL."""

from __future__ import annotations

import logging
import signal
from pathlib import Path

from omegaconf import DictConfig

from ergn_rl.config import validate_training_config
from ergn_rl.training.checkpoints import resume_config
from ergn_rl.training.experiment import Experiment
from ergn_rl.training.run_dir import exclusive_run_dir

log = logging.getLogger("ergn_rl")


def train(cfg: DictConfig, run_dir: str | Path, overrides: list[str] | None = None) -> dict:
    """Train ``cfg.algo`` on ``cfg.env`` with the recipe in ``cfg``; write ``metrics.csv``,
    logs, checkpoints and ``summary.json`` under ``run_dir``; return the summary.
    ``cfg.resume`` continues a previous run in its own directory. The run directory is held
    exclusively throughout (:func:`~ergn_rl.training.run_dir.exclusive_run_dir`)."""
    ckpt, overwrite = None, bool(cfg.get("overwrite"))
    if cfg.get("resume"):
        cfg, ckpt, run_dir = resume_config(cfg, overrides or [])
    validate_training_config(cfg)
    with exclusive_run_dir(run_dir, resume=ckpt is not None, overwrite=overwrite):
        return _run(cfg, run_dir, ckpt)


def _run(cfg: DictConfig, run_dir: str | Path, ckpt: dict | None) -> dict:
    """The loop itself, in the held run directory."""
    exp = Experiment(cfg, run_dir, ckpt)                      # build
    if exp.remaining <= 0:
        log.info("nothing to do: %d frames already collected", exp.counters.frames)
        return {"frames": exp.counters.frames, "run_dir": str(run_dir)}
    exp.build_data()
    exp.open_outputs()
    with GracefulStop() as stop:
        for batch in exp.collector:
            exp.collect(batch)                                # replay, or the on-policy batch
            exp.update()                                      # the algorithm's steps, schedules
            exp.log(force=stop.requested)                     # metrics.csv, logger, progress
            exp.checkpoint_if_due()                           # periodic checkpoints
            if stop.requested:
                break
    return exp.finish(interrupted=stop.requested)             # last.pt, final.pt, evaluation


class GracefulStop:
    """SIGINT / SIGTERM set a flag; the loop saves a checkpoint and returns cleanly."""

    def __init__(self) -> None:
        self.requested = False
        self._old = {}

    def __enter__(self):
        for sig in (signal.SIGINT, signal.SIGTERM):
            try:
                self._old[sig] = signal.signal(sig, self._handle)
            except ValueError:  # not in the main thread (e.g. some launchers)
                pass
        return self

    def _handle(self, signum, frame) -> None:
        if self.requested:  # second signal: stop now
            raise KeyboardInterrupt
        log.warning("received signal %d: finishing this batch, saving a checkpoint", signum)
        self.requested = True

    def __exit__(self, *exc) -> None:
        for sig, old in self._old.items():
            signal.signal(sig, old)

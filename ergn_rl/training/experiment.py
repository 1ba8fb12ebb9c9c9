"""One training run as named steps: build, collect, update, log, checkpoint, finish.

:func:`ergn_rl.training.loop.train` calls them in order, CleanRL-style; this class (like
BenchMARL's ``Experiment``) holds what every algorithm shares, and its algorithm part
(:mod:`ergn_rl.training.algorithms`: DQN, QMIX / VDN, MAPPO / IPPO) supplies the rest:

| piece            | from                                                               |
|------------------|--------------------------------------------------------------------|
| ``algo``           | :func:`~ergn_rl.training.algorithms.make_algorithm` (``algo``): the  |
|                  | policy, the loss, the optimiser, the data path, the update step    |
| ``collector``      | ``Collector`` / ``MultiSyncCollector`` / Ray (``collector``, ``loop``) |
| outputs          | ``metrics.csv``, the TorchRL logger, checkpoints, ``summary.json``     |

The algorithm part's pieces are reachable as the experiment's attributes too
(``exp.loss_module``, ``exp.buffer``, ``exp.egreedy`` ...).
"""

from __future__ import annotations

import json
import logging
import time
from pathlib import Path

import torch
from omegaconf import DictConfig, OmegaConf
from tensordict import TensorDictBase

from ergn_rl.config import resolve_device
from ergn_rl.envs import UAVExplorationEnv, make_env, scenario_fields
from ergn_rl.envs.keys import EPISODE_RETURN
from ergn_rl.evaluation import evaluate_policy
from ergn_rl.evaluation.outputs import save_eval_outputs
from ergn_rl.policies.checkpoint import config_of, save_checkpoint, set_rng_state
from ergn_rl.policies.factory import policy_label
from ergn_rl.training import builders as B
from ergn_rl.training import loop_state as LS
from ergn_rl.training.algorithms import make_algorithm
from ergn_rl.training.algorithms.base import NonFiniteLossError
from ergn_rl.training.checkpoints import Counters, next_multiple, restore, training_payload
from ergn_rl.training.progress import (
    COLUMNS,
    MetricsCSV,
    Progress,
    drop_rows_after,
    make_logger,
    rss_mb,
)

log = logging.getLogger("ergn_rl")

__all__ = ["Experiment", "NonFiniteLossError", "episode_metrics"]


class Experiment:
    """The pieces of one run and the steps of its loop (see the module's table)."""

    def __init__(self, cfg: DictConfig, run_dir: str | Path, ckpt: dict | None = None) -> None:
        self.cfg, self.run_dir = cfg, Path(run_dir)
        self.device = resolve_device(cfg.device)
        if cfg.threads:
            torch.set_num_threads(int(cfg.threads))
        self.scenario = scenario_fields(cfg.env)
        # the probe draws its seed from torch's generator: before the seed is set, so that the
        # network's initial weights depend on cfg.seed alone
        probe = UAVExplorationEnv(**self.scenario, batch_size=[1], device=self.device)
        torch.manual_seed(int(cfg.seed))
        self.algo = make_algorithm(cfg, probe, self.device, self.run_dir)
        self.counters, self.prior_seconds = Counters(), 0.0
        self.resume_from = ckpt
        if ckpt is not None:
            self.counters, self.prior_seconds = restore(
                ckpt, self.algo.policy_net, self.algo.loss_module, self.algo.optimizer)
            log.info("resumed from %s at %d frames", cfg.resume, self.counters.frames)
        self.remaining = int(cfg.loop.total_frames) - self.counters.frames
        self.start = time.perf_counter()
        self.start_frames = self.counters.frames
        self.collect_s = self.update_s = 0.0
        self.row = {}

    def __getattr__(self, name: str):
        """The algorithm part's pieces (``exp.actor``, ``exp.buffer``, ``exp.egreedy`` ...)."""
        algo = self.__dict__.get("algo")
        if algo is None or name.startswith("__"):
            raise AttributeError(name)
        return getattr(algo, name)

    # --- build ----------------------------------------------------------------------------
    def build_data(self) -> None:
        """The collector and the algorithm's data path (a replay buffer sized from one real
        transition, or none); a resumed run puts back the state its checkpoint holds
        (:mod:`ergn_rl.training.loop_state`)."""
        cfg, algo = self.cfg, self.algo
        exact = self._exact_state()
        # an inexact resume sees new episodes; an exact one restores the worlds below
        seed = int(cfg.seed) + (0 if exact else 1000 * self.counters.iteration)
        env = make_env(self.scenario, int(cfg.env.batch), self.device, seed, algo.primers) \
            if cfg.collector.kind == "sync" else None
        algo.build_data(self)
        self.follow_schedules()
        self.collector = B.make_collector(cfg, env, algo.explore_policy, self.remaining,
                                          algo.primers, self.device, algo.postproc)
        if exact:
            algo.load_data(exact, self.ckpt_dir)
            LS.restore(exact["loop_state"], self.collector, algo.target_updater)
            set_rng_state(exact["rng"])  # last: building the pieces above drew from it
            if not exact.get("replay"):
                log.info("exact resume: the worlds' state restored")

    @property
    def ckpt_dir(self) -> Path:
        return self.run_dir / "checkpoints"

    def exact_resume(self) -> bool:
        """Whether ``last.pt`` holds the loop's state (``loop.exact_resume``, sync collector)."""
        return bool(self.cfg.loop.get("exact_resume", False)) \
            and self.cfg.collector.kind == "sync"

    def _exact_state(self) -> dict | None:
        """The resumed checkpoint, when it holds an exact state this run can use."""
        ckpt = self.resume_from
        if ckpt is None:
            return None
        if not self.exact_resume():
            log.warning("resume: not exact (loop.exact_resume=false or collector=%s): weights, "
                        "optimiser and counters restored; new episodes start and a replay "
                        "buffer refills", self.cfg.collector.kind)
            return None
        if "loop_state" not in ckpt:
            log.warning("resume: %s holds no loop state (an older or periodic checkpoint): "
                        "the replay buffer refills and new episodes start", self.cfg.resume)
            return None
        LS.check_same_data(config_of(ckpt), self.cfg)
        return ckpt

    def follow_schedules(self) -> None:
        """The algorithm's schedules (epsilon) for the next batch, from the frame count."""
        self.algo.follow_schedules(self.counters.frames)

    # --- the loop's steps -----------------------------------------------------------------
    def collect(self, batch: TensorDictBase) -> None:
        """Count the batch, keep its episode statistics, hand it to the algorithm (replay, or
        the on-policy batch)."""
        self.collect_s += time.perf_counter() - self._mark
        self.batch_frames = batch.numel()
        self.counters.frames += self.batch_frames
        self.counters.iteration += 1
        self.stats = episode_metrics(batch)
        self.counters.episodes += self.stats.pop("episodes_done")
        self.algo.collect(batch)

    def update(self) -> None:
        """The algorithm's gradient steps for this batch, its schedules, the workers' weights."""
        start = time.perf_counter()
        self.algo.update(self.counters)
        self.follow_schedules()
        if self.cfg.collector.kind != "sync":
            self.collector.update_policy_weights_()
        self.update_s += time.perf_counter() - start

    def log(self, force: bool = False) -> None:
        """One row of ``metrics.csv`` (and the TorchRL logger) every ``loop.log_every``
        batches."""
        elapsed = time.perf_counter() - self.start
        self.row = {**vars(self.counters), **self.stats, **self.algo.metrics(),
                    "lr": self.algo.optimizer.param_groups[0]["lr"],
                    "fps": (self.counters.frames - self.start_frames) / max(elapsed, 1e-9),
                    "collect_s": self.collect_s, "update_s": self.update_s,
                    "elapsed_s": elapsed, "rss_mb": rss_mb()}
        if self.counters.iteration % self.cfg.loop.log_every == 0 or force:
            self.metrics_csv.write(self.row)
            if self.logger is not None:
                for k, v in self.row.items():
                    if isinstance(v, (int, float)) and k != "frames":
                        self.logger.log_scalar(k, v, step=self.counters.frames)
        self.progress.update(self.batch_frames, self.row)
        self._mark = time.perf_counter()  # collection of the next batch starts now

    def checkpoint(self, name: str, exact: bool = False) -> Path:
        """Save ``checkpoints/<name>``; ``exact`` adds the loop's state and the algorithm's
        data (the replay buffer; with ``loop.exact_resume``), and removes the replay dumps it
        replaces."""
        algo = self.algo
        seconds = self.prior_seconds + time.perf_counter() - self.start
        payload = training_payload(self.cfg, algo.policy_net, algo.loss_module, algo.optimizer,
                                   algo.epsilon, self.counters, seconds)
        exact = exact and self.exact_resume()
        if exact:
            payload["loop_state"] = LS.capture(self.collector, algo.target_updater)
            payload.update(algo.save_data(self.ckpt_dir, self.counters.frames))
        path = save_checkpoint(self.ckpt_dir / name, payload)
        if exact:
            LS.prune_replays(self.ckpt_dir, keep=payload.get("replay"))
        return path

    def checkpoint_if_due(self) -> None:
        if self.next_ckpt and self.counters.frames >= self.next_ckpt:
            self.checkpoint(f"frames_{self.counters.frames:09d}.pt")
            self.checkpoint("last.pt", exact=True)
            self.next_ckpt = next_multiple(self.counters.frames, self.cfg.loop.checkpoint_every)

    # --- around the loop ------------------------------------------------------------------
    def open_outputs(self) -> None:
        """The run directory's config, metrics file, logger and progress display."""
        cfg = self.cfg
        self.run_dir.mkdir(parents=True, exist_ok=True)
        (self.run_dir / "config.yaml").write_text(OmegaConf.to_yaml(cfg, resolve=True))
        if self.resume_from is not None:  # rows logged after the checkpoint happen again
            drop_rows_after(self.run_dir, self.counters.iteration, self.counters.frames)
        self.metrics_csv = MetricsCSV(self.run_dir / "metrics.csv",
                                      COLUMNS + self.algo.extra_columns)
        self.logger = make_logger(cfg, self.run_dir, exp_name=f"{cfg.algo.name}_s{cfg.seed}")
        self.progress = Progress(cfg.loop.progress, int(cfg.loop.total_frames),
                                 self.counters.frames)
        self._mark = time.perf_counter()
        self.next_ckpt = next_multiple(self.counters.frames, cfg.loop.checkpoint_every)

    def finish(self, interrupted: bool) -> dict:
        """Final checkpoints, the greedy evaluation, ``summary.json``; returns the summary."""
        self.progress.close()
        self.metrics_csv.close()
        final = self.checkpoint("last.pt", exact=True)
        self.collector.shutdown()
        if not interrupted and self.counters.frames >= self.cfg.loop.total_frames:
            final = self.checkpoint("final.pt")
        summary = {"run_dir": ".", "checkpoint": f"checkpoints/{final.name}",  # run-relative
                   **vars(self.counters), "interrupted": interrupted,
                   "train_seconds": self.prior_seconds + time.perf_counter() - self.start,
                   "collect_seconds": self.collect_s, "update_seconds": self.update_s}
        if self.cfg.eval.episodes and not interrupted:
            result = evaluate_policy(self.algo.actor, self.scenario,
                                     episodes=int(self.cfg.eval.episodes),
                                     seed=self.eval_seed(), device=self.device,
                                     primers=self.algo.primers)
            summary["eval"] = save_eval_outputs(result, self.run_dir / "eval",
                                                label=policy_label(self.cfg.algo))
            if self.logger is not None:
                for k, v in summary["eval"].items():
                    if isinstance(v, (int, float)):
                        self.logger.log_scalar(f"eval/{k}", v, step=self.counters.frames)
        (self.run_dir / "summary.json").write_text(json.dumps(summary, indent=2))
        log.info("done: %s", json.dumps({k: v for k, v in summary.items() if k != "eval"}))
        return summary

    def eval_seed(self) -> int:
        """The end-of-training evaluation's seed: ``eval.seed``, or (null, and in configs saved
        before it existed) the run's seed + 10000."""
        seed = self.cfg.eval.get("seed")
        return int(self.cfg.seed) + 10_000 if seed is None else int(seed)


def episode_metrics(batch: TensorDictBase) -> dict:
    """Mean end-of-episode statistics over the episodes that ended in ``batch`` ([B, T])."""
    done = batch.get(("next", "done")).squeeze(-1)
    n_done = int(done.sum())
    if n_done == 0:
        return {"episodes_done": 0}
    nxt = batch.get("next")
    ret = nxt.get(EPISODE_RETURN)[done]  # [K, N, 1]
    mean_return = ret.mean().item()
    return {
        "episodes_done": n_done,
        "episode_return": mean_return,
        # the paper's plotted scale: the sum over UAVs / 100 (the DGN code's constant)
        "return_paper_scale": mean_return * ret.shape[-2] / 100.0,
        "coverage": nxt.get("coverage")[done].float().mean().item(),
        "repaired": nxt.get("repaired")[done].float().mean().item(),
        "faults": nxt.get("faults")[done].float().mean().item(),
    }

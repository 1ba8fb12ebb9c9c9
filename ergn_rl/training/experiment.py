"""One training run as named steps: build, collect, update, log, checkpoint, finish.

:func:`ergn_rl.training.loop.train` calls them in order, CleanRL-style; this class (like
BenchMARL's ``Experiment``) holds the TorchRL pieces they share:

| piece            | from                                                               |
|------------------|--------------------------------------------------------------------|
| ``value_net``      | :func:`ergn_rl.policies.make_value_net_from_cfg` (``algo``)          |
| ``explore_policy`` | ``QValueActor`` + epsilon-greedy (``explore``)                       |
| ``loss_module``    | ``DQNLoss`` + ``SoftUpdate`` / ``HardUpdate`` (``td``), Adam (``optim``) |
| ``postproc``       | per-agent done flags + shaped TD reward (``reward``)                 |
| ``collector``      | ``Collector`` / ``MultiSyncCollector`` / Ray (``collector``, ``loop``) |
| ``buffer``         | ``TensorDictReplayBuffer`` (``replay``)                              |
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
from ergn_rl.envs.keys import ACTION, CHOSEN_ACTION_VALUE, EPISODE_RETURN
from ergn_rl.evaluation import evaluate_policy
from ergn_rl.evaluation.outputs import save_eval_outputs
from ergn_rl.policies import make_qvalue_actor, make_value_net_from_cfg, value_net_primers
from ergn_rl.policies.checkpoint import config_of, save_checkpoint, set_rng_state
from ergn_rl.training import builders as B
from ergn_rl.training import loop_state as LS
from ergn_rl.training import replay as R
from ergn_rl.training.checkpoints import Counters, next_multiple, restore, training_payload
from ergn_rl.training.exploration import GUIDE_ACTION
from ergn_rl.training.n_step import n_step_returns
from ergn_rl.training.progress import MetricsCSV, Progress, drop_rows_after, make_logger, rss_mb

log = logging.getLogger("ergn_rl")


#: the ``speed`` group of a config saved before it existed: every switch off
SPEED_EXACT = {"fused_adam": False, "fast_kernels": False, "autocast": None}


class NonFiniteLossError(FloatingPointError):
    """The loss became NaN or infinite; the last good checkpoint is kept."""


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
        self._build_learner(probe)
        self.counters, self.prior_seconds = Counters(), 0.0
        self.resume_from = ckpt
        if ckpt is not None:
            self.counters, self.prior_seconds = restore(ckpt, self.value_net, self.loss_module,
                                                        self.optimizer)
            log.info("resumed from %s at %d frames", cfg.resume, self.counters.frames)
        self.remaining = int(cfg.loop.total_frames) - self.counters.frames
        self.start = time.perf_counter()
        self.start_frames = self.counters.frames
        self.collect_s = self.update_s = 0.0
        self.last_loss, self.row = float("nan"), {}
        self.last_margin = float("nan")

    # --- build ----------------------------------------------------------------------------
    def _build_learner(self, probe: UAVExplorationEnv) -> None:
        cfg, device = self.cfg, self.device
        self.value_net = make_value_net_from_cfg(cfg.algo, probe.obs_dim, device)
        self.primers = tuple(value_net_primers(self.value_net, probe.n_agents))
        action_spec = probe.full_action_spec_unbatched.to(device)
        self.actor = make_qvalue_actor(self.value_net, action_spec)
        self.learn_guide = float(cfg.td.margin_coef) > 0
        self.explore_policy, self.egreedy = B.make_exploration(
            self.actor, action_spec, cfg.explore, device, record_guide=self.learn_guide)
        speed = cfg.get("speed") or OmegaConf.create(SPEED_EXACT)
        self.loss_module, self.target_updater = B.make_loss(self.actor, cfg.td,
                                                            bool(speed.fast_kernels))
        self.optimizer = B.make_optimizer(self.loss_module, cfg.optim, speed)
        self.precision = lambda: B.update_precision(speed, device)
        self.postproc = B.make_postproc(cfg.reward, cfg.env)
        self.seq_len = R.sequence_len(cfg.replay, self.value_net)
        if self.seq_len > 1:
            R.use_sequence_training(self.value_net)
        self.burn_in = int(cfg.replay.burn_in) if self.seq_len > 1 else 0
        self.keys = R.transition_keys(self.value_net, sequences=self.seq_len > 1)
        if self.learn_guide:
            self.keys.append(GUIDE_ACTION)

    def build_data(self) -> None:
        """The collector and the replay buffer (sized from one real transition); a resumed
        run puts back the state its checkpoint holds (:mod:`ergn_rl.training.loop_state`)."""
        cfg = self.cfg
        exact = self._exact_state()
        # an inexact resume sees new episodes; an exact one restores the worlds below
        seed = int(cfg.seed) + (0 if exact else 1000 * self.counters.iteration)
        env = make_env(self.scenario, int(cfg.env.batch), self.device, seed, self.primers) \
            if cfg.collector.kind == "sync" else None
        step_bytes = R.bytes_per_step(self._probe_transition())
        capacity = R.buffer_capacity(cfg.replay, step_bytes, self.run_dir)
        self.buffer = R.make_replay_buffer(cfg.replay, capacity, self.run_dir / "buffer",
                                           self.seq_len, self.burn_in)
        self.follow_schedules()
        self.collector = B.make_collector(cfg, env, self.explore_policy, self.remaining,
                                          self.primers, self.device, self.postproc)
        log.info("replay: %d world-steps x %d bytes = %.2f GB", capacity, step_bytes,
                 capacity * step_bytes / 1e9)
        if exact:
            LS.load_replay(self.buffer, self.ckpt_dir, exact["replay"])
            LS.restore(exact["loop_state"], self.collector, self.target_updater)
            set_rng_state(exact["rng"])  # last: building the pieces above drew from it
            log.info("exact resume: %d world-steps of replay and the worlds' state restored",
                     len(self.buffer))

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
        if ckpt is None or not self.exact_resume():
            return None
        if "loop_state" not in ckpt:
            log.warning("resume: %s holds no loop state (an older or periodic checkpoint): "
                        "the replay buffer refills and new episodes start", self.cfg.resume)
            return None
        LS.check_same_data(config_of(ckpt), self.cfg)
        return ckpt

    def _probe_transition(self) -> TensorDictBase:
        """One stored world-step, built as the loop builds them (for the buffer's size)."""
        env = make_env(self.scenario, 1, self.device, 0, self.primers)
        with torch.no_grad():
            batch = self.postproc(env.rollout(1, self.actor, auto_reset=True))
        env.close()
        if self.learn_guide:  # what the explore policy adds (sized only: no guide call)
            batch.set(GUIDE_ACTION, torch.zeros_like(batch.get(ACTION)))
        if self.seq_len > 1:
            batch.set(R.TRAJ_IDS, torch.zeros(batch.shape, dtype=torch.long))
        td = self.cfg.td
        return n_step_returns(batch.select(*self.keys), int(td.n_step), float(td.gamma))[0, 0]

    def follow_schedules(self) -> None:
        """Epsilon for the next batch, from the frame count (resume-safe)."""
        self.egreedy.eps.fill_(B.epsilon_at(self.counters.frames, self.cfg.explore,
                                            int(self.cfg.loop.init_random_frames)))

    # --- the loop's steps -----------------------------------------------------------------
    def collect(self, batch: TensorDictBase) -> None:
        """Count the batch, keep its episode statistics, store its (n-step) transitions."""
        self.collect_s += time.perf_counter() - self._mark
        self.batch_frames = batch.numel()
        self.counters.frames += self.batch_frames
        self.counters.iteration += 1
        self.stats = episode_metrics(batch)
        self.counters.episodes += self.stats.pop("episodes_done")
        self.q_mean = batch.get(CHOSEN_ACTION_VALUE).mean().item()  # at acting time
        transitions = n_step_returns(batch.select(*self.keys), int(self.cfg.td.n_step),
                                     float(self.cfg.td.gamma))
        self.buffer.extend(transitions.reshape(-1).to("cpu"))

    def update(self) -> None:
        """``loop.updates_per_batch`` DQN steps once the buffer holds ``init_random_frames``
        world-steps (the frame count on a fresh run; an inexact resume refills that much first)."""
        cfg, start = self.cfg, time.perf_counter()
        if len(self.buffer) >= max(cfg.loop.init_random_frames, cfg.replay.batch_size):
            outs = torch.stack([self.gradient_step()
                                for _ in range(int(cfg.loop.updates_per_batch))])
            self.last_loss = outs["loss"].mean().item()
            if self.learn_guide:
                self.last_margin = outs["loss_margin"].mean().item()
        self.follow_schedules()
        if cfg.collector.kind != "sync":
            self.collector.update_policy_weights_()
        self.update_s += time.perf_counter() - start

    def gradient_step(self) -> TensorDictBase:
        """One DQN update; returns the loss module's outputs, detached."""
        sample = self.buffer.sample().to(self.device)
        if self.seq_len > 1:  # [n_slices, seq_len]: the LSTM runs along the slices
            sample = sample.reshape(-1, self.burn_in + self.seq_len)
            sample = R.refresh_recurrent_state(self.value_net, sample, self.burn_in)
        with self.precision():
            out = self.loss_module(sample)
        loss = out["loss"]
        if not torch.isfinite(loss):
            raise NonFiniteLossError(
                f"loss became {loss.item()} at {self.counters.frames} frames (update "
                f"{self.counters.updates}); last good checkpoint kept in "
                f"{self.run_dir / 'checkpoints'}. Lower optim.lr or set optim.max_grad_norm.")
        self.optimizer.zero_grad(set_to_none=True)
        loss.backward()
        if self.cfg.optim.max_grad_norm is not None:
            torch.nn.utils.clip_grad_norm_(self.loss_module.parameters(),
                                           float(self.cfg.optim.max_grad_norm))
        self.optimizer.step()
        self.target_updater.step()
        self.counters.updates += 1
        return out.detach()

    def log(self, force: bool = False) -> None:
        """One row of ``metrics.csv`` (and the TorchRL logger) every ``loop.log_every``
        batches."""
        elapsed = time.perf_counter() - self.start
        self.row = {**vars(self.counters), **self.stats, "epsilon": float(self.egreedy.eps),
                    "lr": self.optimizer.param_groups[0]["lr"], "loss": self.last_loss,
                    "q_mean": self.q_mean,
                    "fps": (self.counters.frames - self.start_frames) / max(elapsed, 1e-9),
                    "collect_s": self.collect_s, "update_s": self.update_s,
                    "elapsed_s": elapsed, "rss_mb": rss_mb()}
        if self.learn_guide:
            self.row["loss_margin"] = self.last_margin
        if self.counters.iteration % self.cfg.loop.log_every == 0 or force:
            self.metrics_csv.write(self.row)
            if self.logger is not None:
                for k, v in self.row.items():
                    if isinstance(v, (int, float)) and k != "frames":
                        self.logger.log_scalar(k, v, step=self.counters.frames)
        self.progress.update(self.batch_frames, self.row)
        self._mark = time.perf_counter()  # collection of the next batch starts now

    def checkpoint(self, name: str, exact: bool = False) -> Path:
        """Save ``checkpoints/<name>``; ``exact`` adds the loop's state and the replay buffer
        (with ``loop.exact_resume``), and removes the replay dumps it replaces."""
        seconds = self.prior_seconds + time.perf_counter() - self.start
        payload = training_payload(
            self.cfg, self.value_net, self.loss_module, self.optimizer, float(self.egreedy.eps),
            self.counters, seconds)
        exact = exact and self.exact_resume()
        if exact:
            payload["loop_state"] = LS.capture(self.collector, self.target_updater)
            payload["replay"] = LS.save_replay(self.buffer, self.ckpt_dir, self.counters.frames)
        path = save_checkpoint(self.ckpt_dir / name, payload)
        if exact:
            LS.prune_replays(self.ckpt_dir, keep=payload["replay"])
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
        self.metrics_csv = MetricsCSV(self.run_dir / "metrics.csv")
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
            result = evaluate_policy(self.actor, self.scenario,
                                     episodes=int(self.cfg.eval.episodes),
                                     seed=int(self.cfg.seed) + 10_000, device=self.device,
                                     primers=self.primers)
            summary["eval"] = save_eval_outputs(result, self.run_dir / "eval",
                                                label=self.cfg.algo.name)
            if self.logger is not None:
                for k, v in summary["eval"].items():
                    if isinstance(v, (int, float)):
                        self.logger.log_scalar(f"eval/{k}", v, step=self.counters.frames)
        (self.run_dir / "summary.json").write_text(json.dumps(summary, indent=2))
        log.info("done: %s", json.dumps({k: v for k, v in summary.items() if k != "eval"}))
        return summary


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

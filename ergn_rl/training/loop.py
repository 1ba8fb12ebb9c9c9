"""The training loop: collect with epsilon-greedy, store transitions, take DQN steps, log,
checkpoint. One function to read top to bottom, CleanRL-style; the parts come from TorchRL
(``Collector``, ``TensorDictReplayBuffer``, ``DQNLoss``, ``SoftUpdate``/``HardUpdate``)."""

from __future__ import annotations

import json
import logging
import signal
import time
from dataclasses import asdict, dataclass
from pathlib import Path

import torch
from omegaconf import DictConfig, OmegaConf
from tensordict import TensorDictBase

from ergn_rl.training import builders as B
from ergn_rl.training.checkpoint import (
    config_of,
    load_checkpoint,
    resolve_checkpoint_path,
    rng_state,
    save_checkpoint,
    set_rng_state,
)
from ergn_rl.training.config import apply_cli_overrides, resolve_device, validate_config
from ergn_rl.training.n_step import n_step_returns
from ergn_rl.training.progress import MetricsCSV, Progress, make_logger

log = logging.getLogger("ergn_rl")

# fields that shape the network: a resumed run must keep them
MODEL_FIELDS = ("name", "hidden", "gat_layers", "heads", "q_hidden", "lstm_hidden",
                "lstm_layers", "lstm_position", "lstm_cell", "dueling")


class NonFiniteLossError(FloatingPointError):
    """The loss became NaN or infinite; the last good checkpoint is kept."""


@dataclass
class Counters:
    frames: int = 0
    updates: int = 0
    iteration: int = 0
    episodes: int = 0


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


def episode_metrics(batch: TensorDictBase) -> dict:
    """Mean end-of-episode statistics over the episodes that ended in ``batch`` ([B, T])."""
    done = batch.get(("next", "done")).squeeze(-1)
    n_done = int(done.sum())
    if n_done == 0:
        return {"episodes_done": 0}
    nxt = batch.get("next")
    ret = nxt.get(B.EPISODE_RETURN_KEY)[done]  # [K, N, 1]
    n_agents = ret.shape[-2]
    mean_return = ret.mean().item()
    return {
        "episodes_done": n_done,
        "episode_return": mean_return,
        # the paper's plotted scale: sum over UAVs / 100 (the DGN code's constant), see SCENARIO
        "return_paper_scale": mean_return * n_agents / 100.0,
        "coverage": nxt.get("coverage")[done].float().mean().item(),
        "repaired": nxt.get("repaired")[done].float().mean().item(),
        "faults": nxt.get("faults")[done].float().mean().item(),
    }


def _resume_config(cfg: DictConfig, overrides: list[str]) -> tuple[DictConfig, dict]:
    """The saved config, with this command's explicit field overrides applied on top."""
    ckpt = load_checkpoint(cfg.resume)
    saved = config_of(ckpt)
    merged = apply_cli_overrides(saved, cfg, overrides, skip=("resume",))
    for field in MODEL_FIELDS:
        before, after = saved.algo.get(field), merged.algo.get(field)
        if before != after:
            raise ValueError(f"invalid config: algo.{field}={after!r} cannot change on resume "
                             f"(the checkpoint has {before!r})")
    merged.resume = str(resolve_checkpoint_path(cfg.resume))
    return merged, ckpt


def train(cfg: DictConfig, run_dir: str | Path, overrides: list[str] | None = None) -> dict:
    """Train ``cfg.algo`` on ``cfg.env``; write ``metrics.csv``, logs and checkpoints under
    ``run_dir``; return a summary dict. ``cfg.resume`` continues a previous run in its own dir."""
    ckpt = None
    if cfg.get("resume"):
        cfg, ckpt = _resume_config(cfg, overrides or [])
        run_dir = resolve_checkpoint_path(cfg.resume).parent.parent
    validate_config(cfg)
    if cfg.algo.scripted:
        raise ValueError(f"invalid config: algo={cfg.algo.name!r} is a scripted policy with "
                         "nothing to train; evaluate it with "
                         f"`python -m ergn_rl.evaluate algo={cfg.algo.name}`")
    device = resolve_device(cfg.device)
    scenario = B.env_kwargs(cfg.env)
    probe = B.make_env(scenario, 1, device)  # validates the scenario before any file is written
    run_dir = Path(run_dir)
    run_dir.mkdir(parents=True, exist_ok=True)
    if cfg.threads:
        torch.set_num_threads(int(cfg.threads))
    torch.manual_seed(int(cfg.seed))
    train_cfg = cfg.train

    # --- the pieces ------------------------------------------------------------------------
    value_net = B.make_value_net_from_cfg(cfg.algo, probe.base_env.obs_dim, device)
    primers = tuple(B.value_net_primers(value_net, probe.base_env.n_agents))
    action_spec = probe.full_action_spec_unbatched.to(device)
    probe.close()
    actor = B.make_qvalue_actor(value_net, action_spec)
    explore_policy, egreedy = B.make_exploration(actor, action_spec, train_cfg, device)
    loss_module, target_updater = B.make_loss(actor, train_cfg)
    optimizer = torch.optim.Adam(loss_module.parameters(), lr=float(train_cfg.lr),
                                 weight_decay=float(train_cfg.weight_decay))
    counters = Counters()
    prior_seconds = 0.0  # training time of the earlier processes of a resumed run
    if ckpt is not None:
        value_net.load_state_dict(ckpt["value_net"])
        loss_module.load_state_dict(ckpt["loss"])
        optimizer.load_state_dict(ckpt["optimizer"])
        counters = Counters(**ckpt["counters"])
        prior_seconds = _prior_seconds(ckpt, resolve_checkpoint_path(cfg.resume).parent.parent)
        set_rng_state(ckpt["rng"])
        log.info("resumed from %s at %d frames", cfg.resume, counters.frames)

    remaining = int(train_cfg.total_frames) - counters.frames
    if remaining <= 0:
        log.info("nothing to do: %d frames already collected", counters.frames)
        return {"frames": counters.frames, "run_dir": str(run_dir)}
    env_seed = int(cfg.seed) + 1000 * counters.iteration  # a resumed run sees fresh episodes
    env = B.make_env(scenario, int(cfg.env.batch), device, env_seed, primers) \
        if cfg.collector.kind == "sync" else None
    postproc = B.make_postproc(train_cfg, cfg.env)

    def follow_schedules(frames: int) -> None:
        """Epsilon, the learning rate and the rescuer's bonus for the next batch."""
        egreedy.eps.fill_(B.epsilon_at(frames, train_cfg))
        for group in optimizer.param_groups:
            group["lr"] = B.anneal_at(frames, train_cfg.lr, train_cfg.lr_end, train_cfg)
        postproc.rescuer_bonus = B.anneal_at(frames, train_cfg.rescuer_bonus,
                                             train_cfg.rescuer_bonus_end, train_cfg)

    follow_schedules(counters.frames)
    collector = B.make_collector(cfg, env, explore_policy, remaining, primers, device, postproc)
    seq_len = B.sequence_len(train_cfg, value_net)
    if seq_len > 1:
        B.use_sequence_training(value_net)
    burn_in = int(train_cfg.burn_in) if seq_len > 1 else 0
    buffer = B.make_replay_buffer(train_cfg, run_dir / "buffer", seq_len, burn_in)
    keys = B.transition_keys(value_net, sequences=seq_len > 1)
    n_step = int(train_cfg.get("n_step", 1))

    (run_dir / "config.yaml").write_text(OmegaConf.to_yaml(cfg, resolve=True))
    metrics_csv = MetricsCSV(run_dir / "metrics.csv")
    logger = make_logger(cfg, run_dir, exp_name=f"{cfg.algo.name}_s{cfg.seed}")
    progress = Progress(train_cfg.progress, int(train_cfg.total_frames), counters.frames)
    ckpt_dir = run_dir / "checkpoints"
    next_ckpt = _next_multiple(counters.frames, train_cfg.checkpoint_every)

    def checkpoint(name: str) -> Path:
        return save_checkpoint(ckpt_dir / name, {
            "config": OmegaConf.to_yaml(cfg, resolve=True),
            "value_net": value_net.state_dict(), "loss": loss_module.state_dict(),
            "optimizer": optimizer.state_dict(), "epsilon": float(egreedy.eps),
            "counters": asdict(counters), "rng": rng_state(),
            "train_seconds": prior_seconds + time.perf_counter() - start})

    # --- the loop --------------------------------------------------------------------------
    start, start_frames = time.perf_counter(), counters.frames
    collect_s = update_s = 0.0
    t_mark = time.perf_counter()
    last_loss = float("nan")
    with GracefulStop() as stop:
        for batch in collector:
            collect_s += time.perf_counter() - t_mark
            frames = batch.numel()
            counters.frames += frames
            counters.iteration += 1
            stats = episode_metrics(batch)
            transitions = n_step_returns(batch.select(*keys), n_step, float(train_cfg.gamma))
            buffer.extend(transitions.reshape(-1).to("cpu"))
            counters.episodes += stats.pop("episodes_done")

            t_up = time.perf_counter()
            q_mean = batch.get(("agents", "chosen_action_value")).mean().item()  # acting time
            losses = []
            # learning starts once the buffer holds init_random_frames world-steps: the same as
            # the frame count on a fresh run; a resumed run (whose buffer is not checkpointed)
            # refills that much first instead of fitting its first batches over and over
            if len(buffer) >= max(train_cfg.init_random_frames, train_cfg.batch_size):
                for _ in range(int(train_cfg.updates_per_batch)):
                    sample = buffer.sample().to(device)
                    if seq_len > 1:  # [n_slices, seq_len]: the LSTM runs along the slices
                        sample = sample.reshape(-1, burn_in + seq_len)
                        sample = B.refresh_recurrent_state(value_net, sample, burn_in)
                    loss = loss_module(sample)["loss"]
                    if not torch.isfinite(loss):
                        raise NonFiniteLossError(
                            f"loss became {loss.item()} at {counters.frames} frames "
                            f"(update {counters.updates}); last good checkpoint kept in "
                            f"{ckpt_dir}. Lower train.lr or set train.max_grad_norm.")
                    optimizer.zero_grad(set_to_none=True)
                    loss.backward()
                    if train_cfg.max_grad_norm is not None:
                        torch.nn.utils.clip_grad_norm_(loss_module.parameters(),
                                                       float(train_cfg.max_grad_norm))
                    optimizer.step()
                    target_updater.step()
                    counters.updates += 1
                    losses.append(loss.detach())
                last_loss = torch.stack(losses).mean().item()
            follow_schedules(counters.frames)
            if cfg.collector.kind != "sync":
                collector.update_policy_weights_()
            update_s += time.perf_counter() - t_up

            elapsed = time.perf_counter() - start
            row = {**asdict(counters), **stats, "epsilon": float(egreedy.eps),
                   "lr": optimizer.param_groups[0]["lr"], "rescuer_bonus": postproc.rescuer_bonus,
                   "loss": last_loss, "q_mean": q_mean,
                   "fps": (counters.frames - start_frames) / max(elapsed, 1e-9),
                   "collect_s": collect_s, "update_s": update_s, "elapsed_s": elapsed}
            if counters.iteration % train_cfg.log_every == 0 or stop.requested:
                metrics_csv.write(row)
                if logger is not None:
                    for k, v in row.items():
                        if isinstance(v, (int, float)) and k != "frames":
                            logger.log_scalar(k, v, step=counters.frames)
            progress.update(frames, row)
            if next_ckpt and counters.frames >= next_ckpt:
                checkpoint(f"frames_{counters.frames:09d}.pt")
                checkpoint("last.pt")
                next_ckpt = _next_multiple(counters.frames, train_cfg.checkpoint_every)
            if stop.requested:
                break
            t_mark = time.perf_counter()
    collector.shutdown()
    progress.close()
    metrics_csv.close()
    final = checkpoint("last.pt")
    if not stop.requested and counters.frames >= train_cfg.total_frames:
        final = checkpoint("final.pt")
    summary = {"run_dir": str(run_dir), "checkpoint": str(final), **asdict(counters),
               "interrupted": stop.requested,
               "train_seconds": prior_seconds + time.perf_counter() - start,
               "collect_seconds": collect_s, "update_seconds": update_s}
    if cfg.eval.episodes and not stop.requested:
        from ergn_rl.evaluation import evaluate_policy

        result = evaluate_policy(actor, scenario, episodes=int(cfg.eval.episodes),
                                 seed=int(cfg.seed) + 10_000, device=device, primers=primers)
        from ergn_rl.evaluation.outputs import save_eval_outputs

        summary["eval"] = save_eval_outputs(result, run_dir / "eval", label=cfg.algo.name)
    (run_dir / "summary.json").write_text(json.dumps(summary, indent=2))
    if logger is not None and "eval" in summary:
        for k, v in summary["eval"].items():
            if isinstance(v, (int, float)):
                logger.log_scalar(f"eval/{k}", v, step=counters.frames)
    log.info("done: %s", json.dumps({k: v for k, v in summary.items() if k != "eval"}))
    return summary


def _prior_seconds(ckpt: dict, run_dir: Path) -> float:
    """Training seconds before this resume: from the checkpoint, or (checkpoints written before
    it recorded them) from the run's ``summary.json``, else 0."""
    if "train_seconds" in ckpt:
        return float(ckpt["train_seconds"])
    summary = run_dir / "summary.json"
    if summary.exists():
        return float(json.loads(summary.read_text()).get("train_seconds", 0.0))
    return 0.0


def _next_multiple(frames: int, every: int) -> int:
    return 0 if not every else (frames // every + 1) * every

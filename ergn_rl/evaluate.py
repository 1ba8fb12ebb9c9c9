"""Evaluate a checkpoint or a scripted policy greedily over many episodes.

    python -m ergn_rl.evaluate checkpoint=outputs/.../checkpoints/final.pt episodes=100
    python -m ergn_rl.evaluate checkpoint=RUN_DIR env.uavs=20      # another swarm size
    python -m ergn_rl.evaluate algo=frontier episodes=100          # a scripted baseline
    python -m ergn_rl.evaluate checkpoint=RUN_DIR act_epsilon=0.01 # each UAV's own random action

Prints a table (mean, std, 95% CI) and writes ``summary.json``, ``episodes.csv``,
``coverage_curve.csv``/``coverage.png`` (paper Figure 10) and ``episode.gif`` (Figures 13-14).
``act_epsilon`` (default 0: greedy, bit for bit) replaces each UAV's action by a uniform random
one with that probability, each UAV tossing its own coin from a generator seeded by ``seed``
(:mod:`ergn_rl.policies.noise`; scripted policies too); it is recorded in ``summary.json`` and,
when not 0, in the default label (``ergn_lstm [eps 0.01]``). A bad value, or a checkpoint whose
network cannot read the scenario's observation, is refused with one line before Hydra writes
anything.
"""

from __future__ import annotations

import contextlib

import hydra
import torch
from hydra.core.hydra_config import HydraConfig
from omegaconf import DictConfig

from ergn_rl.config.cli import (
    compose_command,
    run_entry_point,
    single_run,
    user_errors_in_one_line,
)
from ergn_rl.config.compose import conf_dir
from ergn_rl.config.schema import EVAL_FIELDS, check_fields, check_scenario, resolve_device
from ergn_rl.envs import make_env, scenario_fields
from ergn_rl.evaluation import EvalResult, rollout
from ergn_rl.evaluation.outputs import format_table, save_eval_outputs
from ergn_rl.policies import load_checkpoint, load_policy, make_scripted_policy
from ergn_rl.policies.checkpoint import config_of
from ergn_rl.policies.loader import check_observation_fits
from ergn_rl.policies.noise import with_action_noise
from ergn_rl.policies.scripted import SCRIPTED


def env_overrides(cfg: DictConfig, overrides: list[str]) -> dict:
    """The scenario fields this command line sets explicitly (``env.uavs=20``)."""
    fields = {o.split("=", 1)[0].lstrip("+~")[4:] for o in overrides
              if o.lstrip("+~").startswith("env.")}
    return {k: v for k, v in scenario_fields(cfg.env).items() if k in fields}


def check_scripted(cfg: DictConfig) -> None:
    """Without a checkpoint: a scripted ``algo=`` and a valid scenario."""
    if cfg.get("algo") is None or cfg.algo.name not in SCRIPTED:
        raise ValueError("invalid config: give checkpoint=PATH, or algo="
                         + " | algo=".join(SCRIPTED) + " for a scripted baseline")
    check_scenario(cfg.env)


def policy_and_env(cfg: DictConfig, overrides: list[str], device) -> tuple:
    """``(policy, env, label)`` for ``checkpoint=`` (with this command's ``env.*`` overrides)
    or a scripted ``algo=``."""
    if cfg.checkpoint:
        policy, env = load_policy(cfg.checkpoint, [cfg.episodes], int(cfg.seed), device,
                                  **env_overrides(cfg, overrides))
        return policy, env, None
    check_scripted(cfg)
    env = make_env(scenario_fields(cfg.env), int(cfg.episodes), device, int(cfg.seed))
    return make_scripted_policy(cfg.algo.name, env.base_env), env, cfg.algo.name


def check_command(cfg: DictConfig, overrides: list[str]) -> None:
    """An evaluation's checks before Hydra writes: its fields, and the scenario its policy will
    run on (the checkpoint's, with this command's ``env.*``)."""
    check_fields(cfg, EVAL_FIELDS)
    resolve_device(cfg.device)
    if cfg.checkpoint:
        trained = scenario_fields(config_of(load_checkpoint(cfg.checkpoint)).env)
        check_observation_fits(trained, {**trained, **env_overrides(cfg, overrides)})
    else:
        check_scripted(cfg)


def check_before_hydra(argv: list[str]) -> contextlib.AbstractContextManager:
    """:func:`check_command` for a single evaluation (not a sweep), before Hydra writes."""
    if single_run(argv):
        check_command(compose_command(argv, "evaluate"), argv)
    return contextlib.nullcontext()


@hydra.main(config_path=str(conf_dir()), config_name="evaluate", version_base="1.3")
@user_errors_in_one_line
def main(cfg: DictConfig) -> float:
    check_fields(cfg, EVAL_FIELDS)
    device = resolve_device(cfg.device)
    hc = HydraConfig.get()
    policy, env, label = policy_and_env(cfg, list(hc.overrides.task), device)
    torch.manual_seed(int(cfg.seed))
    epsilon = float(cfg.get("act_epsilon", 0.0))
    traj, frames = rollout(with_action_noise(policy, epsilon, int(cfg.seed)), env,
                           gif_world=0 if cfg.gif else None, gif_every=int(cfg.gif_every))
    result = EvalResult.from_trajectory(traj, env.base_env.size ** 2, frames)
    out_dir = cfg.out_dir or hc.runtime.output_dir
    label = label or policy.module[0].variant  # the value net's variant
    label = cfg.label or (f"{label} [eps {epsilon:g}]" if epsilon else label)
    summary = save_eval_outputs(result, out_dir, label=label, act_epsilon=epsilon)
    base = env.base_env
    kind = f"act_epsilon={epsilon:g}" if epsilon else "greedy"
    print(format_table(summary, title=f"{label}: {cfg.episodes} {kind} episodes, "
                       f"L={base.size} N={base.n_agents} -> {out_dir}"))
    return float(summary["coverage_final_mean"])


if __name__ == "__main__":
    run_entry_point(main, prepare=check_before_hydra)

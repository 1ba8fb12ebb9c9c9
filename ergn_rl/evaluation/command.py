"""One evaluation command, shared by ``python -m ergn_rl.evaluate`` (one per process) and
:func:`evaluate_lines` (many in one process: the robustness grid).

    from ergn_rl.evaluation.command import evaluate_lines
    evaluate_lines(["out/f0.01 checkpoint=RUN/policy.pt env.fault_rate=0.01 episodes=100"])

    python -m ergn_rl.evaluation.command PLAN    # each line of the file PLAN, in one process

A line is the output folder, then ``ergn_rl.evaluate`` overrides (space-separated); only the
evaluation's ``summary.json`` is written there, the same bytes as the command's.
"""

from __future__ import annotations

import os
import sys
import tempfile
from pathlib import Path

import torch
from omegaconf import DictConfig

from ergn_rl.config.cli import compose_command
from ergn_rl.config.schema import EVAL_FIELDS, check_fields, check_scenario, resolve_device
from ergn_rl.envs import make_env, scenario_fields
from ergn_rl.evaluation.metrics import EvalResult
from ergn_rl.evaluation.outputs import save_eval_outputs
from ergn_rl.evaluation.rollout import rollout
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


def check_command(cfg: DictConfig, overrides: list[str]) -> None:
    """An evaluation's checks before anything is written: its fields, and the scenario its
    policy will run on (the checkpoint's, with this command's ``env.*``)."""
    check_fields(cfg, EVAL_FIELDS)
    resolve_device(cfg.device)
    if cfg.checkpoint:
        trained = scenario_fields(config_of(load_checkpoint(cfg.checkpoint)).env)
        check_observation_fits(trained, {**trained, **env_overrides(cfg, overrides)})
    else:
        check_scripted(cfg)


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


def run_evaluation(cfg: DictConfig, overrides: list[str], out_dir: str | Path,
                   plot: bool = True) -> tuple[dict, object]:
    """Roll the command's policy out (greedy, or with ``act_epsilon``) and write its outputs
    into ``out_dir``; ``(summary, env)``."""
    check_fields(cfg, EVAL_FIELDS)
    policy, env, label = policy_and_env(cfg, overrides, resolve_device(cfg.device))
    torch.manual_seed(int(cfg.seed))
    epsilon = float(cfg.get("act_epsilon", 0.0))
    traj, frames = rollout(with_action_noise(policy, epsilon, int(cfg.seed)), env,
                           gif_world=0 if cfg.gif else None, gif_every=int(cfg.gif_every))
    result = EvalResult.from_trajectory(traj, env.base_env.size ** 2, frames)
    label = label or policy.module[0].variant  # the value net's variant
    label = cfg.label or (f"{label} [eps {epsilon:g}]" if epsilon else label)
    summary = save_eval_outputs(result, out_dir, label=label, plot=plot, act_epsilon=epsilon)
    return summary, env


def evaluate_lines(lines: list[str], log=print) -> None:
    """Run each line (``OUT_DIR OVERRIDE ...``) whose ``OUT_DIR/summary.json`` is missing, in
    this process, keeping only that ``summary.json`` (written last, by a rename: a folder with
    one holds a finished evaluation). Every line is checked before the first one runs."""
    jobs = []
    for line in lines:
        out, *args = line.split()
        if (Path(out) / "summary.json").exists():
            continue
        cfg = compose_command(args, "evaluate")
        check_command(cfg, args)
        jobs.append((Path(out), cfg, args))
    for out, cfg, args in jobs:
        with tempfile.TemporaryDirectory() as tmp:
            run_evaluation(cfg, args, tmp, plot=False)
            out.mkdir(parents=True, exist_ok=True)
            part = out / "summary.json.part"
            part.write_bytes((Path(tmp) / "summary.json").read_bytes())
            os.replace(part, out / "summary.json")
        log(f"done {out}")


def main(argv: list[str] | None = None) -> None:
    """``python -m ergn_rl.evaluation.command PLAN``: the lines of the file PLAN (for example
    ``python -m ergn_rl.evaluation.robustness DIR --plan``'s, with more overrides after each)."""
    args = sys.argv[1:] if argv is None else argv
    if len(args) != 1 or not Path(args[0]).is_file():
        sys.exit("usage: python -m ergn_rl.evaluation.command PLAN  (PLAN: a file of "
                 "'OUT_DIR OVERRIDE ...' lines)")
    lines = [line for line in Path(args[0]).read_text().splitlines() if line.strip()]
    evaluate_lines(lines, log=lambda text: print(text, flush=True))


if __name__ == "__main__":
    main()

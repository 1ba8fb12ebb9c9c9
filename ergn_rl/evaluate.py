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
from hydra.core.hydra_config import HydraConfig
from omegaconf import DictConfig

from ergn_rl.config.cli import (
    compose_command,
    run_entry_point,
    single_run,
    user_errors_in_one_line,
)
from ergn_rl.config.compose import conf_dir
from ergn_rl.evaluation.command import check_command, run_evaluation
from ergn_rl.evaluation.outputs import format_table


def check_before_hydra(argv: list[str]) -> contextlib.AbstractContextManager:
    """:func:`check_command` for a single evaluation (not a sweep), before Hydra writes."""
    if single_run(argv):
        check_command(compose_command(argv, "evaluate"), argv)
    return contextlib.nullcontext()


@hydra.main(config_path=str(conf_dir()), config_name="evaluate", version_base="1.3")
@user_errors_in_one_line
def main(cfg: DictConfig) -> float:
    hc = HydraConfig.get()
    out_dir = cfg.out_dir or hc.runtime.output_dir
    summary, env = run_evaluation(cfg, list(hc.overrides.task), out_dir)
    base, epsilon = env.base_env, summary["act_epsilon"]
    kind = f"act_epsilon={epsilon:g}" if epsilon else "greedy"
    print(format_table(summary, title=f"{summary['label']}: {cfg.episodes} {kind} episodes, "
                       f"L={base.size} N={base.n_agents} -> {out_dir}"))
    return float(summary["coverage_final_mean"])


if __name__ == "__main__":
    run_entry_point(main, prepare=check_before_hydra)

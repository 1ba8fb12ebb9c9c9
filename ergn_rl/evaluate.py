"""Evaluate a checkpoint or a scripted policy greedily over many episodes.

    python -m ergn_rl.evaluate checkpoint=outputs/.../checkpoints/final.pt episodes=100
    python -m ergn_rl.evaluate checkpoint=RUN_DIR env.uavs=20      # another swarm size
    python -m ergn_rl.evaluate algo=frontier episodes=100          # a scripted baseline

Prints a table (mean, std, 95% CI) and writes ``summary.json``, ``episodes.csv``,
``coverage_curve.csv``/``coverage.png`` (paper Figure 10) and ``episode.gif`` (Figures 13-14).
"""

from __future__ import annotations

import logging

import hydra
import torch
from hydra.core.hydra_config import HydraConfig
from omegaconf import DictConfig

log = logging.getLogger("ergn_rl")


def load_policy(cfg: DictConfig, overrides: list[str], device):
    """``(policy, scenario, primers, label)`` for a checkpoint or a scripted ``algo``."""
    from ergn_rl.training import builders as B
    from ergn_rl.training.checkpoint import config_of, load_checkpoint
    from ergn_rl.training.config import apply_cli_overrides, validate_env_fields

    if cfg.checkpoint:
        ckpt = load_checkpoint(cfg.checkpoint, map_location=device)
        train_cfg = config_of(ckpt)
        env_overrides = [o for o in overrides if o.lstrip("+~").startswith("env.")]
        env_cfg = apply_cli_overrides(train_cfg, cfg, env_overrides).env
        scenario = B.env_kwargs(env_cfg)
        policy, primers = B.make_policy_from_checkpoint(ckpt, scenario, device)
        return policy, scenario, primers, train_cfg.algo.name
    if cfg.get("algo") is None or not cfg.algo.get("scripted", False):
        raise ValueError("invalid config: give checkpoint=PATH, or algo=random | algo=frontier "
                         "for a scripted baseline")
    validate_env_fields(cfg.env)
    scenario = B.env_kwargs(cfg.env)
    from ergn_rl.policies.scripted import make_scripted_policy

    probe = B.make_env(scenario, 1, device)
    return make_scripted_policy(cfg.algo.name, probe.base_env), scenario, (), cfg.algo.name


@hydra.main(config_path="../conf", config_name="evaluate", version_base="1.3")
def main(cfg: DictConfig) -> float:
    from ergn_rl.evaluation import evaluate_policy
    from ergn_rl.evaluation.outputs import format_table, save_eval_outputs
    from ergn_rl.training.config import resolve_device

    for field in ("episodes", "gif_every"):
        if not (isinstance(cfg[field], int) and cfg[field] >= 1):
            raise ValueError(f"invalid config: {field}={cfg[field]!r}; allowed: an integer >= 1")
    device = resolve_device(cfg.device)
    hc = HydraConfig.get()
    policy, scenario, primers, label = load_policy(cfg, list(hc.overrides.task), device)
    torch.manual_seed(int(cfg.seed))
    result = evaluate_policy(policy, scenario, episodes=int(cfg.episodes), seed=int(cfg.seed),
                             device=device, primers=primers, gif_world=0 if cfg.gif else None,
                             gif_every=int(cfg.gif_every))
    out_dir = cfg.out_dir or hc.runtime.output_dir
    label = cfg.label or label
    summary = save_eval_outputs(result, out_dir, label=label)
    print(format_table(summary, title=f"{label}: {cfg.episodes} greedy episodes, "
                       f"L={scenario['size']} N={scenario['uavs']} -> {out_dir}"))
    return float(summary["coverage_final_mean"])


if __name__ == "__main__":
    main()

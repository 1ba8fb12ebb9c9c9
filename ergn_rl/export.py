"""Export a trained checkpoint to ONNX: one file that runs a swarm of any size N.

    python -m ergn_rl.export checkpoint=RUN/checkpoints/best.pt out=policy.onnx
    python -m ergn_rl.export checkpoint=PATH out=FILE.onnx verify_uavs=20   # check at N = 20
    python -m ergn_rl.export checkpoint=PATH out=FILE.onnx verify=false max_agents=4096

A Hydra entry point (``conf/export.yaml``; key=value overrides as for ``ergn_rl.train`` and
``ergn_rl.evaluate``). It writes the file, prints the export time, the file size, the graph's
inputs and outputs, and (``verify=true``) how often onnxruntime picks the torch policy's action
over a greedy episode of the trained scenario; any disagreement is an error. The graph interface
is in :mod:`ergn_rl.policies.onnx_export` and ``docs/deployment.md``.
"""

from __future__ import annotations

import hydra
import torch
from omegaconf import DictConfig, OmegaConf

from ergn_rl.config.cli import run_entry_point, user_errors_in_one_line
from ergn_rl.config.compose import conf_dir
from ergn_rl.policies import load_policy
from ergn_rl.policies.onnx_export import export_onnx, verify_onnx

__all__ = ["export_checkpoint", "load_checkpoint_policy", "value_net_of"]


def load_checkpoint_policy(path: str, seed: int = 0, **scenario_overrides) -> tuple:
    """``(greedy policy, one-world env)`` of a checkpoint, on its trained scenario with
    ``scenario_overrides`` (e.g. ``uavs=20``). The only place that loads a checkpoint."""
    return load_policy(path, batch_size=[1], seed=seed, **scenario_overrides)


def value_net_of(policy) -> torch.nn.Module:
    """The value network of a greedy ``QValueActor`` (its first module)."""
    return policy.module[0]


def export_checkpoint(cfg: DictConfig) -> dict:
    """Export (and verify) ``cfg.checkpoint`` to ``cfg.out``; returns the export's record with
    ``"verify"`` (see :func:`~ergn_rl.policies.onnx_export.verify_onnx`) when asked."""
    for field in ("checkpoint", "out"):
        if OmegaConf.is_missing(cfg, field) or not cfg[field]:
            raise ValueError(f"invalid config: {field} is required (python -m ergn_rl.export "
                             "checkpoint=PATH out=FILE.onnx)")
    policy, env = load_checkpoint_policy(cfg.checkpoint, int(cfg.seed))
    info = export_onnx(value_net_of(policy), cfg.out,
                       n_agents_example=int(cfg.n_agents_example or env.base_env.n_agents),
                       max_agents=int(cfg.max_agents), opset_version=cfg.opset)
    if cfg.verify:
        if cfg.verify_uavs:
            policy, env = load_checkpoint_policy(cfg.checkpoint, int(cfg.seed),
                                                 uavs=int(cfg.verify_uavs))
        info["verify"] = verify_onnx(cfg.out, policy, env)
    return info


def _report(info: dict) -> str:
    lines = [f"wrote {info['path']}: {info['bytes'] / 1024:.1f} KiB, exported in "
             f"{info['seconds']:.1f} s (opset {info['opset']})",
             f"inputs {', '.join(info['inputs'])}; outputs {', '.join(info['outputs'])}"]
    check = info.get("verify")
    if check:
        lines.append(f"onnxruntime vs torch over {check['steps']} steps at N = {check['uavs']}: "
                     f"{check['agreement']:.2%} of the actions agree, max |dQ| "
                     f"{check['max_abs_q_diff']:.2e}")
    return "\n".join(lines)


@hydra.main(config_path=str(conf_dir()), config_name="export", version_base="1.3")
@user_errors_in_one_line
def main(cfg: DictConfig) -> None:
    info = export_checkpoint(cfg)
    print(_report(info))
    check = info.get("verify")
    if check and check["agreement"] < 1.0:
        raise SystemExit(f"error: onnxruntime disagrees with the torch policy on "
                         f"{1 - check['agreement']:.2%} of the actions")


if __name__ == "__main__":
    run_entry_point(main)

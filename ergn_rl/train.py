"""Train a policy: ``python -m ergn_rl.train algo=ergn_lstm env.uavs=10``.

Sweeps: ``python -m ergn_rl.train -m algo=dqn,dgn,ergn,ergn_lstm seed=0,1,2``. Every field is in
``conf/`` with its default and a comment; the loop itself lives in :mod:`ergn_rl.training.loop`.
"""

from __future__ import annotations

import logging

import hydra
from hydra.core.hydra_config import HydraConfig
from omegaconf import DictConfig

log = logging.getLogger("ergn_rl")


@hydra.main(config_path="../conf", config_name="config", version_base="1.3")
def main(cfg: DictConfig) -> float:
    from ergn_rl.training.loop import train

    hc = HydraConfig.get()
    summary = train(cfg, hc.runtime.output_dir, overrides=list(hc.overrides.task))
    # the returned value is what Hydra sweepers optimise: final greedy coverage
    return float(summary.get("eval", {}).get("coverage_final_mean", float("nan")))


if __name__ == "__main__":
    main()

"""Train a policy: ``python -m ergn_rl.train algo=ergn_lstm env.uavs=10``.

``recipe=paper`` trains with the paper's method; sweeps:
``python -m ergn_rl.train -m algo=dqn,dgn,ergn,ergn_lstm seed=0,1,2``. Every field is in
``conf/`` with its default and a comment; the loop lives in :mod:`ergn_rl.training.loop`.
"""

from __future__ import annotations

import hydra
from hydra.core.hydra_config import HydraConfig
from omegaconf import DictConfig

from ergn_rl.config.cli import run_entry_point, user_errors_in_one_line
from ergn_rl.config.compose import conf_dir
from ergn_rl.training.loop import train


@hydra.main(config_path=str(conf_dir()), config_name="config", version_base="1.3")
@user_errors_in_one_line
def main(cfg: DictConfig) -> float:
    hc = HydraConfig.get()
    summary = train(cfg, hc.runtime.output_dir, overrides=list(hc.overrides.task))
    # the returned value is what Hydra sweepers optimise: final greedy coverage
    return float(summary.get("eval", {}).get("coverage_final_mean", float("nan")))


if __name__ == "__main__":
    run_entry_point(main)

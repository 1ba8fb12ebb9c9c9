"""A learning test: on a small scenario, a short training run's greedy policy explores clearly
more than the random policy (20 evaluation episodes each, same seed)."""

from __future__ import annotations

import pytest

from ergn_rl.envs import scenario_fields
from ergn_rl.evaluation import evaluate_policy
from ergn_rl.policies.scripted import RandomPolicy
from ergn_rl.training.loop import train
from tests.conftest import compose

pytestmark = pytest.mark.slow

BUDGET = ["env=small", "env.batch=16", "algo=dgn", "algo.hidden=64", "algo.q_hidden=[64]",
          "loop.total_frames=32000", "loop.frames_per_batch=800",
          "loop.init_random_frames=1600", "explore.eps_frames=16000", "explore.eps_end=0.05",
          "replay.batch_size=64", "loop.updates_per_batch=16", "optim.lr=1e-3",
          "loop.checkpoint_every=0", "eval.episodes=20", "logger=none", "threads=1",
          "seed=0"]


def test_trained_policy_beats_random_by_a_clear_margin(tmp_path):
    cfg = compose(BUDGET)
    summary = train(cfg, tmp_path)
    trained = summary["eval"]["coverage_final_mean"]
    random = evaluate_policy(RandomPolicy(seed=0), scenario_fields(cfg.env), episodes=20,
                             seed=int(cfg.seed) + 10_000).coverage_curve[:, -1].float().mean()
    assert trained > float(random) + 10, (trained, float(random))
    assert trained > 1.4 * float(random), (trained, float(random))

"""A learning test: on a small scenario, a short training run's greedy policy explores clearly
more than the random policy (20 evaluation episodes each, same seed)."""

from __future__ import annotations

import pytest

from ergn_rl.evaluation import evaluate_policy
from ergn_rl.policies.scripted import RandomPolicy
from ergn_rl.training.builders import env_kwargs
from ergn_rl.training.loop import train
from tests.conftest import compose

pytestmark = pytest.mark.slow

BUDGET = ["env=small", "env.batch=16", "algo=dgn", "algo.hidden=64", "algo.q_hidden=[64]",
          "train.total_frames=32000", "train.frames_per_batch=800",
          "train.init_random_frames=1600", "train.eps_frames=16000", "train.eps_end=0.05",
          "train.batch_size=64", "train.updates_per_batch=16", "train.lr=1e-3",
          "train.checkpoint_every=0", "eval.episodes=20", "logger=none", "threads=1",
          "seed=0"]


def test_trained_policy_beats_random_by_a_clear_margin(tmp_path):
    cfg = compose(BUDGET)
    summary = train(cfg, tmp_path)
    trained = summary["eval"]["coverage_final_mean"]
    random = evaluate_policy(RandomPolicy(seed=0), env_kwargs(cfg.env), episodes=20,
                             seed=int(cfg.seed) + 10_000).coverage_curve[:, -1].float().mean()
    assert trained > float(random) + 10, (trained, float(random))
    assert trained > 1.4 * float(random), (trained, float(random))

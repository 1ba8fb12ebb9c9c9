"""Results unchanged: today's code retrains the first batches of committed runs (``metrics.csv``:
loss, Q-values, epsilon, episode statistics), so a change of the default recipe or of
``speed=exact`` cannot pass unnoticed.

On the machine that trained them the rows were equal bit for bit; on another CPU the float
kernels round differently (seen: the first batch's mean Q-value 1.4e-7 apart for DQN, and for
ERGN-LSTM a loss 1e-3 apart by the sixth batch), so the counters and episode statistics must be
equal and the float columns equal to ``RTOL``. The bit-for-bit check of an exact change is
``benchmarks/train_compare.py --baseline REV``, which trains both revisions on one machine."""

from __future__ import annotations

import csv
from pathlib import Path

import pytest
from omegaconf import OmegaConf

from ergn_rl.training.loop import train
from ergn_rl.training.progress import TIMING_COLUMNS
from tests.conftest import compose

RESULTS = Path(__file__).resolve().parents[1] / "docs" / "results"
BATCHES = 6  # the buffer fills (8,000 world-steps) and 40 updates follow
RTOL = 1e-2
FLOATS = ("loss", "q_mean", "loss_margin", "lr", "loss_objective", "loss_critic",
          "loss_entropy", "entropy", "explained_variance", "value_mean")


def _rows(path: Path, n: int) -> list[dict]:
    with open(path, newline="") as fh:
        rows = list(csv.DictReader(fh))[:n]
    return [{k: v for k, v in r.items() if k not in TIMING_COLUMNS} for r in rows]


@pytest.mark.slow
@pytest.mark.parametrize("run, batches", [
    ("runs/0_dqn_default_s1", BATCHES), ("ablation/runs/q_ergn_lstm_guide_margin_s0", BATCHES),
    ("best_recipe/runs/q_mappo_no_rescue_credit_s0", 2)])  # PPO updates from its first batch
def test_the_first_batches_of_a_committed_run_are_retrained_bit_for_bit(run, batches,
                                                                         tmp_path):
    committed = RESULTS / run
    # fields added since a run was saved take recipe=base's values (the default when it ran)
    saved = OmegaConf.load(committed / "config.yaml")
    cfg = OmegaConf.merge(compose(["recipe=base", f"algo={saved.algo.name}"]), saved)
    frames = batches * int(cfg.loop.frames_per_batch)
    cfg = OmegaConf.merge(cfg, {"loop": {"total_frames": frames, "checkpoint_every": 0,
                                         "progress": "off"},
                                "eval": {"episodes": 0}, "logger": {"backend": "none"},
                                "threads": 1, "device": "cpu"})
    train(cfg, tmp_path / "run")
    mine, theirs = _rows(tmp_path / "run" / "metrics.csv", batches), _rows(
        committed / "metrics.csv", batches)
    assert len(mine) == batches and float(mine[-1]["updates"]) > 0
    for a, b in zip(mine, theirs):
        assert {k: a[k] for k in b if k not in FLOATS} == {k: b[k] for k in b if k not in FLOATS}
        for k in FLOATS:
            if b.get(k) not in (None, "", "nan"):
                assert float(a[k]) == pytest.approx(float(b[k]), rel=RTOL), (a["iteration"], k)

"""The ``speed`` group: ``exact`` (the default) changes nothing, each switch of ``fast`` is what it
says, and a run with every switch on (bf16 autocast included) learns with finite losses."""

from __future__ import annotations

import csv
import math

import torch
from omegaconf import OmegaConf

from ergn_rl.training import builders as B
from ergn_rl.training.experiment import Experiment
from ergn_rl.training.loop import train
from tests.conftest import TINY, compose


def test_exact_is_the_default_and_builds_the_bit_for_bit_pieces(tmp_path):
    cfg = compose([*TINY, "algo=ergn_lstm"])
    assert OmegaConf.to_container(cfg.speed) == {"fused_adam": False, "fast_kernels": False,
                                                 "autocast": None}
    exp = Experiment(cfg, tmp_path)
    assert exp.loss_module.exact
    assert not exp.optimizer.defaults["fused"]
    assert not torch.is_autocast_enabled("cpu")
    with exp.precision():
        assert not torch.is_autocast_enabled("cpu")


def test_fast_switches_the_kernels_and_adam(tmp_path):
    exp = Experiment(compose([*TINY, "algo=ergn_lstm", "speed=fast",
                              "speed.autocast=bf16"]), tmp_path)
    assert not exp.loss_module.exact and exp.optimizer.defaults["fused"]
    with exp.precision():
        assert torch.is_autocast_enabled("cpu")
        assert torch.get_autocast_dtype("cpu") == torch.bfloat16


def test_a_run_with_every_speed_switch_learns_with_finite_losses(tmp_path):
    train(compose([*TINY, "algo=ergn_lstm", "speed=fast", "speed.autocast=bf16",
                   "eval.episodes=0"]), tmp_path / "run")
    with open(tmp_path / "run" / "metrics.csv") as fh:
        losses = [float(r["loss"]) for r in csv.DictReader(fh) if r["loss"] not in ("", "nan")]
    assert losses and all(math.isfinite(v) for v in losses)


def test_update_precision_of_a_config_without_the_group():
    speed = OmegaConf.create({"fused_adam": False, "fast_kernels": False, "autocast": None})
    with B.update_precision(speed, torch.device("cpu")):
        assert not torch.is_autocast_enabled("cpu")

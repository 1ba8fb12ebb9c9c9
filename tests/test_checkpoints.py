"""Checkpoints: atomic writes, clear errors for broken files, the upgrade of older formats, the
one loader at another swarm size, and the committed policies still give their recorded numbers."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
import torch

from ergn_rl import load_policy
from ergn_rl.evaluation import EvalResult, rollout
from ergn_rl.policies import CheckpointError, load_checkpoint, save_checkpoint, upgrade
from ergn_rl.policies.checkpoint import FORMAT_VERSION, CheckpointWriteError, config_of

# format-1 checkpoints of an earlier report, with the numbers they were evaluated to
RUNS = Path(__file__).resolve().parents[1] / "docs" / "results" / "sixth_report" / "runs"


def test_checkpoint_write_is_atomic(tmp_path, monkeypatch):
    path = tmp_path / "ckpt.pt"
    save_checkpoint(path, {"counters": {"frames": 1}})

    def broken_save(obj, fh):
        fh.write(b"partial")
        raise OSError("disk full")

    monkeypatch.setattr(torch, "save", broken_save)
    with pytest.raises(CheckpointWriteError, match="disk full"):  # one line naming the path
        save_checkpoint(path, {"counters": {"frames": 2}})
    monkeypatch.undo()
    assert torch.load(path, weights_only=True)["counters"]["frames"] == 1
    assert not path.with_name("ckpt.pt.tmp").exists()


@pytest.mark.parametrize("content", ["truncated", "foreign", "text"])
def test_a_broken_or_foreign_file_is_named_as_not_a_checkpoint(content, tmp_path):
    path = tmp_path / "policy.pt"
    good = (RUNS / "0_dqn_s0" / "policy.pt").read_bytes()
    if content == "truncated":
        path.write_bytes(good[: len(good) // 2])
    elif content == "foreign":
        torch.save({"weights": torch.zeros(3)}, path)
    else:
        path.write_text("hello")
    with pytest.raises(CheckpointError, match=r"not an ergn_rl checkpoint \(corrupt or "
                                              r"truncated\): .*policy\.pt"):
        load_checkpoint(path)


def test_a_missing_checkpoint_names_the_path(tmp_path):
    with pytest.raises(CheckpointError, match="checkpoint not found: .*nope.pt"):
        load_checkpoint(tmp_path / "nope.pt")


def test_upgrade_regroups_a_version_1_config_and_fills_the_fields_added_since():
    old = torch.load(RUNS / "3_ergn_lstm_s0" / "policy.pt", weights_only=True)
    assert old["format_version"] == 1 and "train:" in old["config"]
    new = upgrade(old)
    cfg = config_of(new)
    assert new["format_version"] == FORMAT_VERSION and "train" not in cfg
    assert (cfg.td.n_step, cfg.td.gamma, cfg.reward.team, cfg.reward.scale) == (3, 0.95, 0.5, 0.1)
    assert (cfg.explore.guide, cfg.explore.guide_uniform) == ("frontier", 0.3)
    assert cfg.reward.stranded_bonus == 0.0  # the sixth report's runs predate it
    assert cfg.env.frontier_sensors and cfg.env.near_offsets  # the observation they saw
    assert cfg.loop.total_frames == 800_000 and cfg.replay.batch_size == 128
    assert upgrade(new)["config"] == new["config"]  # idempotent


def test_a_future_format_is_refused_with_the_supported_range():
    with pytest.raises(CheckpointError, match="unsupported checkpoint format 99"):
        upgrade({"format_version": 99, "config": "{}"})


def test_load_policy_runs_a_trained_swarm_at_another_size():
    policy, env = load_policy(RUNS / "3_ergn_lstm_s0" / "policy.pt", batch_size=[3], seed=0,
                              uavs=20)
    td = env.rollout(5, policy)
    assert td["agents", "action"].shape == (3, 5, 20)
    assert td["next", "agents", "recurrent_state_h"].abs().sum() > 0


def test_load_policy_refuses_a_map_the_position_code_cannot_hold():
    with pytest.raises(ValueError, match="env.position_bits=7 does not fit the checkpoint"):
        load_policy(RUNS / "0_dqn_s0" / "policy.pt", position_bits=7)


@pytest.mark.parametrize("run", ["0_dqn_s0", "3_ergn_lstm_s0"])
def test_committed_policies_evaluate_to_their_recorded_numbers(run):
    recorded = json.loads((RUNS / run / "evaluation_summary.json").read_text())
    policy, env = load_policy(RUNS / run / "policy.pt", batch_size=[recorded["episodes"]],
                              seed=12345)
    torch.manual_seed(12345)
    traj, _ = rollout(policy, env)
    summary = EvalResult.from_trajectory(traj, env.base_env.size ** 2).summary()
    for key in ("coverage_final_mean", "coverage_100_mean", "repaired_mean", "healthy_100_mean"):
        assert summary[key] == pytest.approx(recorded[key], abs=1e-6), key

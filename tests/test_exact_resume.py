"""Exact resume: a run stopped at a checkpoint (or killed at any moment, chaos test) and resumed
gives the same ``metrics.csv`` rows and weights, bit for bit, as the run that never stopped; a
failed checkpoint write keeps the previous checkpoint and says which path failed."""

from __future__ import annotations

import csv
import errno
import os
import random
import subprocess
import sys
import time

import pytest
import torch

from ergn_rl.envs import UAVExplorationEnv
from ergn_rl.policies.checkpoint import (
    SLOW_SAVE_ENV,
    CheckpointWriteError,
    load_checkpoint,
    save_checkpoint,
)
from ergn_rl.training.loop import train
from ergn_rl.training.progress import TIMING_COLUMNS, drop_rows_after
from tests.conftest import ROOT, TINY, compose, run_cli

#: a tiny run with a checkpoint after every collector batch
SHORT = [*TINY, "eval.episodes=0", "loop.checkpoint_every=400", "loop.total_frames=1200"]


def _rows(run_dir) -> list[dict]:
    with open(run_dir / "metrics.csv") as fh:
        return [{k: v for k, v in r.items() if k not in TIMING_COLUMNS}
                for r in csv.DictReader(fh)]


def _weights(run_dir, name="final.pt") -> dict:
    return torch.load(run_dir / "checkpoints" / name, weights_only=True)["value_net"]


def _assert_same_run(a, b) -> None:
    rows_a, rows_b = _rows(a), _rows(b)
    assert [r["iteration"] for r in rows_b] == [r["iteration"] for r in rows_a]  # no duplicate
    assert rows_b == rows_a
    wa, wb = _weights(a), _weights(b)
    assert wa.keys() == wb.keys() and all(torch.equal(wa[k], wb[k]) for k in wa)


def test_world_state_round_trip_continues_the_same_episodes():
    env = UAVExplorationEnv(size=8, uavs=4, max_steps=12, batch_size=[3], seed=1,
                            beacon_radius=4, sense_radius=4)
    td = env.reset()
    gen = torch.Generator().manual_seed(0)
    actions = torch.randint(5, (30, 3, 4), generator=gen)
    for t in range(7):
        td = env.step_and_maybe_reset(td.set(("agents", "action"), actions[t]))[1]
    state = env.world_state()
    twin = UAVExplorationEnv(size=8, uavs=4, max_steps=12, batch_size=[3], seed=99,
                             beacon_radius=4, sense_radius=4)
    twin.load_world_state(state)
    td_twin = td.clone()
    for t in range(7, 30):  # crosses episode ends: resets draw from the restored generator
        out, td = env.step_and_maybe_reset(td.set(("agents", "action"), actions[t]))
        out_twin, td_twin = twin.step_and_maybe_reset(
            td_twin.set(("agents", "action"), actions[t]))
        assert (out == out_twin).all()
    with pytest.raises(ValueError, match="does not fit"):
        UAVExplorationEnv(size=8, uavs=5, batch_size=[3]).load_world_state(state)


@pytest.mark.parametrize("algo", ["ergn_lstm"])
def test_a_resumed_run_is_the_run_that_never_stopped(algo, tmp_path):
    base = [*SHORT, f"algo={algo}"]
    whole, split = tmp_path / "whole", tmp_path / "split"
    train(compose(base), whole)
    train(compose([*base, "loop.total_frames=800"]), split)
    assert (split / "checkpoints" / "replay_000000800").is_dir()
    train(compose([*base, f"resume={split}"]), tmp_path / "hydra",
          overrides=[f"resume={split}", "loop.total_frames=1200"])
    _assert_same_run(whole, split)
    # only the replay dump that last.pt names is kept
    assert [p.name for p in (split / "checkpoints").glob("replay_*")] == ["replay_000001200"]


def test_an_exact_resume_refuses_a_changed_world_field(tmp_path):
    run = tmp_path / "run"
    train(compose([*SHORT, "algo=dqn", "loop.total_frames=400"]), run)
    with pytest.raises(ValueError, match=r"env\.batch=4 cannot change on an exact resume"):
        train(compose([*SHORT, "algo=dqn", f"resume={run}", "env.batch=4"]), tmp_path / "h",
              overrides=[f"resume={run}", "env.batch=4", "loop.total_frames=800"])


def test_resume_drops_the_rows_logged_after_the_checkpoint(tmp_path):
    (tmp_path / "metrics.csv").write_text("iteration,frames,loss\n1,400,1.0\n2,800,2.0\n"
                                          "3,1200,3.0\n")
    scalars = tmp_path / "logs" / "x" / "scalars"
    scalars.mkdir(parents=True)
    (scalars / "loss.csv").write_text("400,1.0\n800,2.0\n1200,3.0\n")
    assert drop_rows_after(tmp_path, iteration=2, frames=800) == 1
    assert (tmp_path / "metrics.csv").read_text().splitlines()[-1] == "2,800,2.0"
    assert (scalars / "loss.csv").read_text() == "400,1.0\n800,2.0\n"


# --- chaos: SIGKILL at three moments, one in the middle of a checkpoint write ---------------

def _start(args, log, slow_save: float | None = None) -> subprocess.Popen:
    env = {**os.environ, "WANDB_MODE": "offline", "OMP_NUM_THREADS": "1"}
    env.pop(SLOW_SAVE_ENV, None)
    if slow_save:
        env[SLOW_SAVE_ENV] = str(slow_save)
    return subprocess.Popen([sys.executable, "-m", "ergn_rl.train", *args], cwd=ROOT, env=env,
                            stdout=log, stderr=subprocess.STDOUT)


def _kill_when(proc, ready, timeout=120.0) -> None:
    t0 = time.time()
    while not ready():
        assert proc.poll() is None, "the run ended before it could be killed"
        assert time.time() - t0 < timeout, "the moment to kill never came"
        time.sleep(0.01)
    proc.kill()
    proc.wait()


def _metric_rows(run) -> int:
    path = run / "metrics.csv"
    return len(path.read_text().splitlines()) - 1 if path.exists() else 0


@pytest.mark.slow
def test_chaos_sigkill_three_times_then_the_run_is_bit_for_bit_the_same(tmp_path):
    rng = random.Random(0)
    args = [*SHORT, "algo=ergn", "loop.total_frames=3200"]
    whole, run = tmp_path / "whole", tmp_path / "run"
    run_cli("ergn_rl.train", [*args, f"hydra.run.dir={whole}"])
    resume = [*args, f"resume={run}", f"hydra.run.dir={tmp_path / 'h'}"]
    log = open(tmp_path / "out.log", "wb")
    last = run / "checkpoints" / "last.pt"
    # 1. a random moment of training, once a checkpoint exists
    proc = _start([*args, f"hydra.run.dir={run}"], log)
    rows = rng.randint(2, 3)
    _kill_when(proc, lambda: last.exists() and _metric_rows(run) >= rows)
    # 2. in the middle of a checkpoint write (the test hook pauses before the rename)
    proc = _start(resume, log, slow_save=2.0)
    _kill_when(proc, lambda: any(p.name.endswith(".tmp")
                                 for p in (run / "checkpoints").iterdir()))
    assert load_checkpoint(run)["counters"]["frames"] > 0  # the previous last.pt still loads
    # 3. another random moment
    proc = _start(resume, log)
    done = _metric_rows(run)
    _kill_when(proc, lambda: _metric_rows(run) >= done + rng.randint(1, 2))
    run_cli("ergn_rl.train", resume)
    _assert_same_run(whole, run)


# --- a failed write keeps the previous checkpoint ---------------------------------------------

@pytest.mark.parametrize("code", [errno.ENOSPC, errno.EACCES])
def test_a_failed_checkpoint_write_keeps_the_previous_one(code, tmp_path, monkeypatch):
    path = tmp_path / "checkpoints" / "last.pt"
    save_checkpoint(path, {"config": "a: 1\n", "value_net": {"w": torch.ones(3)}})
    real_save = torch.save

    def failing_save(obj, fh, *a, **k):
        real_save({"partial": torch.zeros(1000)}, fh)  # some bytes reach the disk first
        raise OSError(code, os.strerror(code))

    monkeypatch.setattr(torch, "save", failing_save)
    with pytest.raises(CheckpointWriteError) as err:
        save_checkpoint(path, {"config": "a: 2\n", "value_net": {"w": torch.zeros(3)}})
    message = str(err.value)
    assert "\n" not in message and str(path) in message
    assert os.strerror(code) in message
    monkeypatch.setattr(torch, "save", real_save)
    assert torch.equal(load_checkpoint(path)["value_net"]["w"], torch.ones(3))
    assert not path.with_name("last.pt.tmp").exists()


def test_a_failed_replay_dump_stops_the_run_with_one_line(tmp_path, monkeypatch, capsys):
    from torchrl.data import TensorDictReplayBuffer

    from ergn_rl.config.cli import user_errors_in_one_line

    run = tmp_path / "run"

    def full_disk(self, path):
        raise OSError(errno.ENOSPC, "No space left on device")

    monkeypatch.setattr(TensorDictReplayBuffer, "dumps", full_disk)
    task = user_errors_in_one_line(lambda: train(compose([*SHORT, "algo=dqn"]), run))
    with pytest.raises(SystemExit) as exit_:
        task()
    assert exit_.value.code == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("error: could not write checkpoint ")
    assert str(run / "checkpoints" / "replay_000000400") in err[0] and "No space left" in err[0]
    assert not list((run / "checkpoints").glob("*.tmp")) and not list(
        (run / "checkpoints").glob("replay_*"))
    assert load_checkpoint(run / "checkpoints" / "frames_000000400.pt")  # saved before it

"""Exclusive run directories: a directory in use or holding a run is refused with one line
naming the holder or the run, nothing written; resume and overwrite; unique default names."""

from __future__ import annotations

import contextlib
import json
import multiprocessing
import os
import re
import socket
from pathlib import Path

import pytest
from omegaconf import OmegaConf

from ergn_rl import train as train_cli
from ergn_rl.config import ConfigError, compose_config
from ergn_rl.config.cli import run_entry_point
from ergn_rl.config.compose import run_stamp
from ergn_rl.policies.checkpoint import save_checkpoint
from ergn_rl.training import run_dir as R
from ergn_rl.training.loop import train
from ergn_rl.training.run_dir import RunDirError, exclusive_run_dir
from tests.conftest import TINY


def _fake_run(path: Path) -> Path:
    """A run directory as training leaves it, made by hand (its checkpoint holds a config)."""
    config = OmegaConf.to_yaml(compose_config(["algo=dqn", *TINY]), resolve=True)
    save_checkpoint(path / "checkpoints" / "last.pt", {"config": config, "value_net": {}})
    (path / "metrics.csv").write_text("frames,loss\n400,1.0\n")
    (path / "config.yaml").write_text("seed: 0\n")
    return path


def _snapshot(root: Path) -> dict:
    return {str(p.relative_to(root)): p.read_bytes() if p.is_file() else None
            for p in sorted(root.rglob("*"))}


def _hold(path: str, kwargs: dict, ready, done) -> None:
    R._held.clear()  # a fresh process holds nothing (this one is forked from the test's)
    with exclusive_run_dir(path, **kwargs):
        ready.set()
        done.wait(60)


@contextlib.contextmanager
def held_elsewhere(path: Path, **kwargs):
    """``path`` held by another process for the block; yields that process's pid."""
    ctx = multiprocessing.get_context("fork")
    ready, done = ctx.Event(), ctx.Event()
    proc = ctx.Process(target=_hold, args=(str(path), kwargs, ready, done))
    proc.start()
    try:
        assert ready.wait(30), "the holder did not get the lock"
        yield proc.pid
    finally:
        done.set()
        proc.join(30)


def _try(path: str, conn) -> None:
    R._held.clear()
    try:
        with exclusive_run_dir(path):
            conn.send("ok")
    except RunDirError as err:
        conn.send(str(err))


def claim_elsewhere(path: Path) -> str:
    """Another process's attempt to claim ``path``: ``"ok"`` or its error."""
    ctx = multiprocessing.get_context("fork")
    here, there = ctx.Pipe()
    proc = ctx.Process(target=_try, args=(str(path), there))
    proc.start()
    try:
        assert here.poll(30), "no answer from the other process"
        return here.recv()
    finally:
        proc.join(30)


def _cli(argv: list[str], capsys) -> str:
    """``python -m ergn_rl.train ARGV`` up to Hydra's main, in-process; its one stderr line."""
    def not_reached():
        raise AssertionError("the command reached Hydra's main")

    with pytest.raises(SystemExit) as exit_:
        run_entry_point(not_reached, argv, prepare=train_cli.claim_run_dir)
    lines = capsys.readouterr().err.strip().splitlines()
    assert exit_.value.code == 2 and len(lines) == 1, lines
    return lines[0]


def test_a_directory_in_use_is_refused_naming_its_holder(tmp_path, capsys):
    run = _fake_run(tmp_path / "run")
    with held_elsewhere(run, resume=True) as pid:
        before = _snapshot(run)
        holder = f"is in use by pid {pid} on {socket.gethostname()} (since "
        with pytest.raises(RunDirError, match=re.escape(f"run directory {run} {holder}")):
            with exclusive_run_dir(run, resume=True):
                pass
        assert holder in _cli([f"hydra.run.dir={run}"], capsys)
        assert holder in _cli([f"resume={run}", f"hydra.run.dir={tmp_path / 'other'}"], capsys)
        cfg = compose_config([f"resume={run}"])
        with pytest.raises(RunDirError, match=re.escape(holder)):  # the API takes it too
            train(cfg, tmp_path / "api", overrides=[f"resume={run}"])
        assert _snapshot(run) == before and not (tmp_path / "other").exists()
    with exclusive_run_dir(run, resume=True):  # released when its holder ends
        assert json.loads((run / ".lock").read_text())["pid"] == os.getpid()


def test_a_directory_holding_a_run_is_refused_and_left_untouched(tmp_path, capsys):
    run = _fake_run(tmp_path / "run")
    before = _snapshot(run)
    with pytest.raises(RunDirError, match="already holds a run .metrics.csv, config.yaml, "
                                          "checkpoints.; continue it with resume="):
        with exclusive_run_dir(run):
            pass
    line = _cli([f"hydra.run.dir={run}"], capsys)
    assert line.startswith(f"error: run directory {run} already holds a run")
    with pytest.raises(RunDirError, match="already holds a run"):
        train(compose_config(TINY), run)
    assert _snapshot(run) == before  # no lock file either


def test_overwrite_moves_the_old_run_aside(tmp_path):
    run = _fake_run(tmp_path / "run")
    before = _snapshot(run)
    with exclusive_run_dir(run, overwrite=True):
        assert sorted(p.name for p in run.iterdir()) == [".lock"]
    aside = [p for p in tmp_path.iterdir() if p.name.startswith("run.replaced-")]
    assert len(aside) == 1 and _snapshot(aside[0]) == before
    with pytest.raises(ConfigError, match="overwrite=true; allowed: false with resume="):
        with exclusive_run_dir(aside[0], resume=True, overwrite=True):
            pass


def test_the_lock_is_reentrant_in_one_process(tmp_path):
    run = tmp_path / "run"
    with exclusive_run_dir(run):
        with exclusive_run_dir(run):  # the entry point's claim, then train()'s
            pass
        assert claim_elsewhere(run).startswith(f"run directory {run} is in use by pid "
                                               f"{os.getpid()} on ")
    assert claim_elsewhere(run) == "ok"  # released after the outer block


def test_default_run_directories_are_unique():
    first, second = run_stamp.__wrapped__(), run_stamp.__wrapped__()
    assert first != second and f"_{os.getpid()}-" in first
    run_dir = compose_config([], hydra=True).hydra.run.dir
    assert run_dir == f"outputs/ergn_lstm/{run_stamp()}"
    assert compose_config([], hydra=True).hydra.run.dir == run_dir  # the same in one process


def test_a_trained_run_is_portable_and_refuses_a_second_command(tmp_path, capsys):
    run = tmp_path / "run"
    train(compose_config(["algo=dqn", *TINY, "loop.total_frames=800", "eval.episodes=0",
                          "loop.progress=off"]), run)
    assert "already holds a run" in claim_elsewhere(run)  # not "in use": released at the end
    summary = json.loads((run / "summary.json").read_text())
    assert (summary["run_dir"], summary["checkpoint"]) == (".", "checkpoints/final.pt")
    assert set(json.loads((run / ".lock").read_text())) == {"pid", "host", "since"}
    before = _snapshot(run)
    line = _cli(["algo=dqn", *TINY, f"hydra.run.dir={run}"], capsys)
    assert line.startswith(f"error: run directory {run} already holds a run")
    assert _snapshot(run) == before

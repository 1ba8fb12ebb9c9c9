"""End-to-end runs of the real CLI: every variant trains, logs, checkpoints; evaluation; resume;
a killed run resumes; a terminated run saves; multi_sync collection."""

from __future__ import annotations

import csv
import json
import signal
import subprocess
import sys
import time

import pytest
import torch

from tests.conftest import ROOT, run_cli

pytestmark = pytest.mark.slow


def _rows(run_dir):
    with open(run_dir / "metrics.csv") as fh:
        return list(csv.DictReader(fh))


@pytest.mark.parametrize("algo", ["dqn", "dgn", "ergn", "ergn_lstm"])
def test_every_variant_trains_logs_checkpoints_and_evaluates(algo, tiny, tmp_path):
    run = tmp_path / algo
    run_cli("ergn_rl.train", [f"algo={algo}", *tiny, f"hydra.run.dir={run}"])
    rows = _rows(run)
    assert int(rows[-1]["frames"]) == 1600
    assert int(rows[-1]["updates"]) > 0 and rows[-1]["loss"] not in ("", "nan")
    assert (run / "logs").is_dir() and any((run / "logs").rglob("*.csv"))
    ckpt = torch.load(run / "checkpoints" / "final.pt", weights_only=True)
    assert ckpt["counters"]["frames"] == 1600
    summary = json.loads((run / "summary.json").read_text())
    assert 0 < summary["eval"]["coverage_final_mean"] <= 64

    out = tmp_path / f"{algo}_eval"
    proc = run_cli("ergn_rl.evaluate", [f"checkpoint={run}", "episodes=6", "env.uavs=5",
                                        f"out_dir={out}", f"hydra.run.dir={out}"])
    assert "explored cells at the last step" in proc.stdout
    evaluation = json.loads((out / "summary.json").read_text())
    assert evaluation["episodes"] == 6
    assert (out / "coverage.png").stat().st_size > 1000
    assert (out / "episode.gif").stat().st_size > 1000
    with open(out / "coverage_curve.csv") as fh:
        assert len(list(csv.DictReader(fh))) == 51  # reset + 50 steps of env=small


def test_a_policy_runs_on_a_larger_map_when_its_position_code_fits(tiny, tmp_path):
    run = tmp_path / "dqn"
    run_cli("ergn_rl.train", ["algo=dqn", *tiny, "eval.episodes=0", f"hydra.run.dir={run}"])
    out = tmp_path / "size16"
    run_cli("ergn_rl.evaluate", [f"checkpoint={run}", "episodes=2", "gif=false", "env.size=16",
                                 f"out_dir={out}", f"hydra.run.dir={out}"])
    assert json.loads((out / "summary.json").read_text())["cells"] == 256
    # a code too short for the trained network is refused before any episode runs
    proc = run_cli("ergn_rl.evaluate", [f"checkpoint={run}", "episodes=2", "env.position_bits=4",
                                        f"out_dir={tmp_path / 'x'}",
                                        f"hydra.run.dir={tmp_path / 'x'}"], check=False)
    assert proc.returncode != 0 and "env.position_bits" in proc.stderr
    assert not (tmp_path / "x" / "summary.json").exists()


def test_select_saves_the_best_checkpoint_on_validation_episodes(tiny, tmp_path):
    run = tmp_path / "dgn"
    run_cli("ergn_rl.train", ["algo=dgn", *tiny, "eval.episodes=0", f"hydra.run.dir={run}"])
    proc = run_cli("ergn_rl.select", [str(run), "--episodes", "3"])
    with open(run / "selection.csv") as fh:
        rows = list(csv.DictReader(fh))
    assert [int(r["frames"]) for r in rows] == [800, 1600]  # final.pt repeats frames 1600
    best = max(rows, key=lambda r: (float(r["coverage_final"]), float(r["repaired"])))
    assert [r["selected"] for r in rows].count("True") == 1 and best["selected"] == "True"
    ckpt = torch.load(run / "checkpoints" / "best.pt", weights_only=True)
    assert ckpt["selected_from"] == {"checkpoint": best["checkpoint"], "episodes": 3,
                                     "seed": 777}
    assert "best:" in proc.stdout
    out = tmp_path / "eval"
    run_cli("ergn_rl.evaluate", [f"checkpoint={run / 'checkpoints' / 'best.pt'}", "episodes=2",
                                 "gif=false", f"out_dir={out}", f"hydra.run.dir={out}"])
    assert json.loads((out / "summary.json").read_text())["episodes"] == 2


def test_resume_continues_the_frame_count(tiny, tmp_path):
    run = tmp_path / "run"
    run_cli("ergn_rl.train", ["algo=dgn", *tiny, f"hydra.run.dir={run}"])
    assert torch.load(run / "checkpoints" / "last.pt", weights_only=True)["counters"][
        "updates"] == 16  # 4 batches of 400 world-steps, 4 updates each
    first_seconds = json.loads((run / "summary.json").read_text())["train_seconds"]
    # exact resume: the replay buffer is restored, so the resumed run learns on every batch
    run_cli("ergn_rl.train", ["algo=dgn", *tiny, f"resume={run}", "loop.total_frames=2800",
                              "loop.init_random_frames=800",
                              f"hydra.run.dir={tmp_path / 'resume'}"])
    rows = _rows(run)
    frames = [int(r["frames"]) for r in rows]
    assert frames == sorted(frames) and frames[-1] == 2800 and frames.count(1600) == 1
    ckpt = torch.load(run / "checkpoints" / "last.pt", weights_only=True)
    assert ckpt["counters"]["frames"] == 2800 and ckpt["counters"]["updates"] == 16 + 3 * 4
    # the summary's training time covers both processes
    assert json.loads((run / "summary.json").read_text())["train_seconds"] > first_seconds


def _start(args, tmp_path):
    return subprocess.Popen([sys.executable, "-m", "ergn_rl.train", *args], cwd=ROOT,
                            stdout=open(tmp_path / "out.log", "w"), stderr=subprocess.STDOUT)


def _wait_for(path, proc, timeout=120):
    t0 = time.time()
    while not path.exists():
        assert proc.poll() is None, (path.parent.parent / "out.log").read_text()[-3000:]
        assert time.time() - t0 < timeout, "no checkpoint appeared"
        time.sleep(0.2)


def test_killed_run_resumes_from_its_last_checkpoint(tiny, tmp_path):
    run = tmp_path / "run"
    proc = _start(["algo=ergn", *tiny, "loop.total_frames=400000", "loop.checkpoint_every=400",
                   f"hydra.run.dir={run}"], tmp_path)
    _wait_for(run / "checkpoints" / "last.pt", proc)
    time.sleep(0.5)
    proc.kill()
    proc.wait()
    saved = torch.load(run / "checkpoints" / "last.pt", weights_only=True)["counters"]["frames"]
    assert saved >= 400
    target = saved + 800
    run_cli("ergn_rl.train", ["algo=ergn", *tiny, f"resume={run}",
                              f"loop.total_frames={target}", "eval.episodes=0",
                              f"hydra.run.dir={tmp_path / 'resume'}"])
    ckpt = torch.load(run / "checkpoints" / "last.pt", weights_only=True)
    assert ckpt["counters"]["frames"] == target


def test_sigterm_saves_a_checkpoint_and_exits_cleanly(tiny, tmp_path):
    run = tmp_path / "run"
    proc = _start(["algo=dqn", *tiny, "loop.total_frames=400000", "loop.checkpoint_every=400",
                   f"hydra.run.dir={run}"], tmp_path)
    _wait_for(run / "checkpoints" / "last.pt", proc)
    proc.send_signal(signal.SIGTERM)
    assert proc.wait(timeout=60) == 0
    summary = json.loads((run / "summary.json").read_text())
    assert summary["interrupted"] is True
    ckpt = torch.load(run / "checkpoints" / "last.pt", weights_only=True)
    assert ckpt["counters"]["frames"] == summary["frames"]


def test_multi_sync_collector_with_two_workers(tiny, tmp_path):
    run = tmp_path / "run"
    run_cli("ergn_rl.train", ["algo=ergn", *tiny, "collector=multi_sync", "collector.workers=2",
                              "eval.episodes=0", f"hydra.run.dir={run}"])
    rows = _rows(run)
    assert int(rows[-1]["frames"]) >= 1600 and int(rows[-1]["updates"]) > 0


@pytest.mark.xdist_group("ray")  # one local Ray instance at a time (tests/test_ray.py)
def test_ray_collector_trains_a_checkpoint_that_evaluates(tiny, tmp_path):
    pytest.importorskip("ray")
    run = tmp_path / "run"
    run_cli("ergn_rl.train", ["algo=dgn", *tiny, "collector=ray", "collector.workers=2",
                              "eval.episodes=0", f"hydra.run.dir={run}"])
    rows = _rows(run)
    assert int(rows[-1]["frames"]) >= 1600 and int(rows[-1]["updates"]) > 0
    out = tmp_path / "eval"
    run_cli("ergn_rl.evaluate", [f"checkpoint={run}/checkpoints/final.pt", "episodes=4",
                                 "gif=false", f"out_dir={out}", f"hydra.run.dir={out}"])
    assert 0 < json.loads((out / "summary.json").read_text())["coverage_final_mean"] <= 64


@pytest.mark.parametrize("launcher", ["basic", "local"])
def test_multirun_sweep_and_report(launcher, tiny, tmp_path):
    sweep = tmp_path / "sweep"
    extra = [] if launcher == "basic" else ["hydra/launcher=local", "hydra.launcher.n_jobs=2"]
    run_cli("ergn_rl.train", ["-m", *extra, "algo=dqn,ergn", "seed=0,1", *tiny,
                              "loop.total_frames=800", f"hydra.sweep.dir={sweep}"])
    assert len(list(sweep.glob("*/metrics.csv"))) == 4
    page = tmp_path / "page.md"
    page.write_text("intro\n<!-- results:start -->\nold\n<!-- results:end -->\n"
                    "<!-- seeds:start -->\nold seeds\n<!-- seeds:end -->\noutro\n")
    proc = run_cli("ergn_rl.report", [str(sweep), "--out", str(tmp_path / "report"),
                                      "--inject", str(page)])
    assert "| dqn [base] | 2 |" in proc.stdout and "| ergn [base] | 2 |" in proc.stdout
    text = page.read_text()
    assert "old" not in text and "| dqn [base] | 2 |" in text and text.endswith("outro\n")
    seeds = text.split("<!-- seeds:start -->")[1].split("<!-- seeds:end -->")[0]
    assert "| variant | seed 0 | seed 1 |" in seeds
    assert seeds.count("| dqn [base] | ") == 1 and seeds.count("| ergn [base] | ") == 1
    for name in ("report.md", "results.csv", "training_return.png", "coverage_per_step.png",
                 "healthy_per_step.png"):
        assert (tmp_path / "report" / name).exists(), name


def test_scripted_baseline_evaluates_from_the_cli(tmp_path):
    out = tmp_path / "frontier"
    proc = run_cli("ergn_rl.evaluate", ["algo=frontier", "env=small", "episodes=8", "gif=false",
                                        f"out_dir={out}", f"hydra.run.dir={out}"])
    assert "frontier" in proc.stdout
    assert json.loads((out / "summary.json").read_text())["coverage_final_mean"] > 40


def test_bad_values_fail_fast_from_the_cli(tmp_path):
    proc = run_cli("ergn_rl.train", ["env.uavs=0", f"hydra.run.dir={tmp_path}"], check=False)
    assert proc.returncode != 0 and "uavs" in proc.stderr
    proc = run_cli("ergn_rl.train", ["td.gamma=1.5", f"hydra.run.dir={tmp_path}"], check=False)
    assert proc.returncode != 0 and "td.gamma" in proc.stderr and "[0, 1]" in proc.stderr
    proc = run_cli("ergn_rl.train", ["algo=nope", f"hydra.run.dir={tmp_path}"], check=False)
    assert proc.returncode != 0 and "algo" in proc.stderr
    assert not (tmp_path / "metrics.csv").exists()


def test_wandb_logger_runs_offline(tiny, tmp_path):
    run = tmp_path / "run"
    run_cli("ergn_rl.train", ["algo=dqn", *tiny, "logger=wandb", "loop.total_frames=800",
                              "eval.episodes=0", f"hydra.run.dir={run}"])
    assert list((run / "logs").rglob("offline-run-*")), "no offline wandb run written"


def test_slurm_launcher_config_resolves():
    proc = run_cli("ergn_rl.train", ["hydra/launcher=slurm", "--cfg", "hydra", "-p",
                                     "hydra.launcher"])
    assert "SlurmLauncher" in proc.stdout and "timeout_min: 120" in proc.stdout

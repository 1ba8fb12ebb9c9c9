"""scripts/queue.sh, the studies' resumable job queue: every job trained once, a finished run
never again, an unfinished one moved aside and trained from scratch, bad input one line (also
that of the study scripts speed_check.sh and paper_results.sh)."""

from __future__ import annotations

import os
import subprocess
import sys

import pytest

from ergn_rl.training.loop_state import resumable

from .conftest import ROOT, TINY

ARGS = " ".join(a for a in TINY if not a.startswith(("eval.episodes", "threads", "loop.progress")))


def _queue(*args: str) -> subprocess.CompletedProcess:
    env = {**os.environ, "PY": sys.executable, "OMP_NUM_THREADS": "1", "WANDB_MODE": "offline"}
    return subprocess.run(["bash", str(ROOT / "scripts/queue.sh"), *args], cwd=ROOT, env=env,
                          capture_output=True, text=True, timeout=300)


def test_queue_trains_each_job_once_and_resumes(tmp_path):
    jobs, sweep = tmp_path / "jobs.txt", tmp_path / "sweep"
    jobs.write_text(f"a_s0 algo=dqn seed=0 {ARGS}\n\nb_s1 algo=dqn seed=1 {ARGS}\n")
    (sweep / "b_s1").mkdir(parents=True)
    (sweep / "b_s1" / "metrics.csv").write_text("an interrupted run\n")

    first = _queue(str(jobs), str(sweep))
    assert first.returncode == 0, first.stdout + first.stderr
    assert first.stdout.count(" train ") == 2 and first.stdout.count(" done ") == 2
    for name in ("a_s0", "b_s1"):
        assert (sweep / name / "checkpoints" / "final.pt").is_file()
        assert "eval.episodes=0" in (sweep / name / ".hydra" / "overrides.yaml").read_text()
    aside = [p for p in sweep.iterdir() if p.name.startswith("b_s1.unfinished.")]
    assert len(aside) == 1 and (aside[0] / "metrics.csv").read_text() == "an interrupted run\n"

    stamp = (sweep / "a_s0" / "checkpoints" / "final.pt").stat().st_mtime_ns
    again = _queue(str(jobs), str(sweep), "1")
    assert again.returncode == 0 and " train " not in again.stdout
    assert (sweep / "a_s0" / "checkpoints" / "final.pt").stat().st_mtime_ns == stamp


def test_queue_reports_a_failed_run(tmp_path):
    jobs = tmp_path / "jobs.txt"
    jobs.write_text(f"bad algo=dqn seed=0 loop.total_frames=-1 {ARGS}\n".replace(
        "loop.total_frames=1600 ", ""))
    proc = _queue(str(jobs), str(tmp_path / "sweep"))
    assert proc.returncode == 1 and "FAILED bad" in proc.stdout
    assert "loop.total_frames" in (tmp_path / "sweep" / "bad.log").read_text()


def test_queue_bad_input_is_one_line(tmp_path):
    proc = _queue(str(tmp_path / "missing.txt"), str(tmp_path / "sweep"))
    assert proc.returncode == 2 and proc.stderr.count("\n") == 1 and "usage" in proc.stderr


@pytest.mark.parametrize("algo", ["dqn", "ippo"])  # ippo: on-policy, no replay dump beside last.pt
def test_queue_resumes_an_unfinished_run_that_holds_its_loop_state(tmp_path, algo):
    jobs, sweep = tmp_path / "jobs.txt", tmp_path / "sweep"
    jobs.write_text(f"a_s0 algo={algo} seed=0 {ARGS}\n")
    run = sweep / "a_s0"
    # an unfinished run: stopped at 800 of its 1600 frames (as a kill after that checkpoint)
    subprocess.run([sys.executable, "-m", "ergn_rl.train", *ARGS.split(), f"algo={algo}", "seed=0",
                    "loop.total_frames=800", "eval.episodes=0", f"hydra.run.dir={run}"],
                   cwd=ROOT, check=True, capture_output=True,
                   env={**os.environ, "OMP_NUM_THREADS": "1", "WANDB_MODE": "offline"})
    (run / "checkpoints" / "final.pt").unlink()
    proc = _queue(str(jobs), str(sweep))
    assert proc.returncode == 0 and " resume a_s0" in proc.stdout, proc.stdout + proc.stderr
    assert (run / "checkpoints" / "final.pt").is_file()
    iterations = [line.split(",")[0] for line in (run / "metrics.csv").read_text().splitlines()]
    assert iterations == ["iteration", "1", "2", "3", "4"]
    assert not any(p.name.startswith("a_s0.unfinished") for p in sweep.iterdir())


def test_train_and_keep_skips_the_jobs_kept_before(tmp_path):
    """scripts/train_and_keep.sh trains only the jobs whose run is not kept under OUT yet (a run
    kept on another machine is never trained again)."""
    calls, stub = tmp_path / "calls.txt", tmp_path / "py"
    stub.write_text(  # stands in for python: records each call; a training leaves final.pt
        f'#!/usr/bin/env bash\necho "$*" >> {calls}\n'
        'for a in "$@"; do case $a in hydra.run.dir=*) d=${a#*=}; mkdir -p "$d/checkpoints"; '
        'touch "$d/checkpoints/final.pt";; esac; done\n')
    stub.chmod(0o755)
    jobs, sweep, out = tmp_path / "jobs.txt", tmp_path / "sweep", tmp_path / "kept"
    jobs.write_text("a_s0 algo=dqn seed=0\nb_s1 algo=dqn seed=1\n")
    (out / "a_s0").mkdir(parents=True)
    (out / "a_s0" / "evaluation_summary.json").write_text("{}")
    proc = subprocess.run(["bash", str(ROOT / "scripts/train_and_keep.sh"), str(jobs), str(sweep),
                           str(out)], cwd=ROOT, env={**os.environ, "PY": str(stub)},
                          capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0, proc.stdout + proc.stderr
    trained = [c for c in calls.read_text().splitlines() if "ergn_rl.train" in c]
    assert len(trained) == 1 and "seed=1" in trained[0], trained


def test_a_foreign_last_pt_is_not_resumable(tmp_path):
    (tmp_path / "checkpoints" / "replay_000000400").mkdir(parents=True)
    assert not resumable(tmp_path)                        # no last.pt
    (tmp_path / "checkpoints" / "last.pt").write_bytes(b"state at 400 frames")
    assert not resumable(tmp_path)                        # not a checkpoint: trained again


@pytest.mark.parametrize("script, env, line", [
    ("speed_check.sh", {"CHECK": "qmix"}, "CHECK=qmix; allowed: ergn_lstm | mappo\n"),
    ("paper_results.sh", {"SPEED": "turbo"}, "SPEED=turbo; allowed: exact | fast\n")])
def test_a_study_script_names_a_bad_field_in_one_line_before_any_work(script, env, line,
                                                                       tmp_path):
    proc = subprocess.run(["bash", str(ROOT / "scripts" / script), str(tmp_path / "s")],
                          cwd=ROOT, env={**os.environ, **env}, capture_output=True, text=True,
                          timeout=60)
    assert proc.returncode == 2 and proc.stderr == line
    assert not (tmp_path / "s").exists()

"""One trial of a search (:mod:`ergn_rl.training.search`): its training, run as
``python -m ergn_rl.train`` in ``SWEEP/trials/<n>`` (resumed there when a stopped search left it
unfinished), and its score, the final checkpoint's greedy evaluation on validation episodes.

A trial's directory is named by the number of its first try (user attribute ``dir``), so a
retried trial finds what its first try saved: ``checkpoints/final.pt``, only the score is read;
``checkpoints/last.pt`` with the loop's state (and the ``replay_*`` dump it names, for a replay
method), the run resumes exactly (:func:`ergn_rl.training.loop_state.resumable`); anything else
is moved aside (``<n>.unfinished.<time>``, as ``scripts/queue.sh`` does) and trained from the start.
"""

from __future__ import annotations

import contextlib
import fcntl
import json
import logging
import os
import shutil
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import torch

from ergn_rl.envs import scenario_fields
from ergn_rl.evaluation import evaluate_policy
from ergn_rl.policies import load_checkpoint, policy_from_checkpoint
from ergn_rl.policies.checkpoint import config_of
from ergn_rl.training.loop_state import resumable
from ergn_rl.training.search_plan import SearchPlan
from ergn_rl.training.search_space import as_override

log = logging.getLogger("ergn_rl")

FINAL, LOG = "checkpoints/final.pt", "trial.log"
VALIDATION = "validation.json"
TRAIN = [sys.executable, "-m", "ergn_rl.train"]


class TrialInterrupted(Exception):
    """A trial's training stopped before its last frame (a signal): its rerun resumes it."""


class TrialFailed(Exception):
    """A trial's training exited with an error; the message names its log."""


def trial_dir_number(trial) -> int:
    """The number naming a trial's directory: its own, or the first try's for a retry."""
    return int(trial.user_attrs.get("dir", trial.number))


STOP = threading.Event()
_CHILDREN: set[subprocess.Popen] = set()


@contextlib.contextmanager
def stop_on_signals():
    """SIGINT / SIGTERM: start no new trial and stop the running ones gracefully (each gets
    one SIGTERM, saves ``last.pt`` and exits); a second signal is not caught."""
    def handler(signum, frame):
        log.warning("signal %d: stopping the running trials after their current batch "
                    "(a second signal is not caught)", signum)
        STOP.set()
        for proc in list(_CHILDREN):
            with contextlib.suppress(ProcessLookupError):
                proc.send_signal(signal.SIGTERM)
        for sig in (signal.SIGINT, signal.SIGTERM):
            signal.signal(sig, previous[sig])

    previous = {sig: signal.getsignal(sig) for sig in (signal.SIGINT, signal.SIGTERM)}
    for sig in previous:
        signal.signal(sig, handler)
    try:
        yield
    finally:
        for sig, old in previous.items():
            signal.signal(sig, old)


# --- one trial ------------------------------------------------------------------------------
def run_trial(plan: SearchPlan, trial) -> float:
    """Train the trial in ``SWEEP/trials/<n>`` (unless it has ``final.pt``), score its final
    checkpoint on the validation episodes and record its times; returns the score."""
    if STOP.is_set():
        raise TrialInterrupted("the search is stopping")
    number = trial_dir_number(trial)
    run_dir = plan.sweep_dir / "trials" / str(number)
    start = time.perf_counter()
    wait_until_free(run_dir)
    if not (run_dir / FINAL).is_file():
        train_trial(plan, trial.params, number, run_dir)
    score = validation(run_dir, plan.val_episodes, plan.val_seed, plan.device)
    trial.set_user_attr("seed", int(config_of(load_checkpoint(run_dir / FINAL)).seed))
    trial.set_user_attr("train_seconds", train_seconds(run_dir))
    trial.set_user_attr("wall_seconds", round(time.perf_counter() - start, 1))
    for key in ("val_episodes", "val_seed", "repaired_mean"):
        trial.set_user_attr(key, score[key])
    if not plan.keep_replay:
        drop_replays(run_dir)
    return float(score["coverage_final_mean"])


def train_trial(plan: SearchPlan, params: dict, number: int, run_dir: Path) -> None:
    """Train (or resume) one trial to its last frame; raises :class:`TrialInterrupted` when
    it stopped early, :class:`TrialFailed` when it failed."""
    resume = resumable(run_dir)
    if not resume and run_dir.exists():
        aside = run_dir.with_name(f"{run_dir.name}.unfinished.{int(time.time())}")
        run_dir.rename(aside)
        log.info("trial %d: unfinished run without its loop state moved to %s", number, aside)
    run_dir.mkdir(parents=True, exist_ok=True)
    cmd = trial_command(plan, params, number, run_dir, resume)
    log.info("trial %d: %s %s", number, "resume" if resume else "train", " ".join(cmd[3:]))
    code = launch(cmd, run_dir / LOG, plan.threads)
    if (run_dir / FINAL).is_file():  # its last frame is saved (a signal may come after)
        if code:
            log.warning("trial %d: exit status %d after its final checkpoint", number, code)
        return
    if code > 0 and not STOP.is_set():
        raise TrialFailed(f"trial {number} failed (exit status {code}): see {run_dir / LOG}")
    raise TrialInterrupted(f"trial {number} stopped before its last frame (exit status "
                           f"{code}); a rerun resumes it")


def trial_command(plan: SearchPlan, params: dict, number: int, run_dir: Path,
                  resume: bool) -> list[str]:
    """The train command of a trial: its overrides, or ``resume=`` its own run directory (the
    saved config holds the trial's values)."""
    tail = [f"threads={plan.threads}", "eval.episodes=0", "loop.progress=lines",
            f"hydra.run.dir={run_dir}"]
    if resume:
        return [*TRAIN, f"resume={run_dir}", *tail]
    sampled = [as_override(field, value) for field, value in params.items()]
    return [*TRAIN, *plan.base, *sampled, f"seed={plan.seed_offset + number}", "logger=none",
            *tail]


def launch(cmd: list[str], log_path: Path, threads: int) -> int:
    """Run ``cmd`` with its output appended to ``log_path``; returns its exit status. It runs
    in its own session, so a terminal's Ctrl-C reaches it only through :func:`stop_on_signals`
    (one SIGTERM: a graceful stop)."""
    env = {**os.environ, "OMP_NUM_THREADS": str(max(threads, 1))}
    with open(log_path, "a") as out:
        proc = subprocess.Popen(cmd, stdout=out, stderr=subprocess.STDOUT, env=env,
                                start_new_session=True)
        _CHILDREN.add(proc)
        try:
            return proc.wait()
        finally:
            _CHILDREN.discard(proc)


def wait_until_free(run_dir: Path, poll_s: float = 10.0) -> None:
    """Wait while another process holds ``run_dir`` (a training that outlived a killed
    search); it finishes or stops, and this trial then reads or resumes it."""
    lock = run_dir / ".lock"
    if not lock.is_file():
        return
    with open(lock) as fh:
        while True:
            try:
                fcntl.flock(fh, fcntl.LOCK_EX | fcntl.LOCK_NB)
                fcntl.flock(fh, fcntl.LOCK_UN)
                return
            except BlockingIOError:
                if STOP.is_set():
                    raise TrialInterrupted(f"{run_dir} is still in use") from None
                log.info("%s is in use by %s; waiting", run_dir, lock.read_text().strip())
                time.sleep(poll_s)


def train_seconds(run_dir: Path) -> float:
    """Training seconds of the run, resumes included (``summary.json``)."""
    try:
        return round(float(json.loads((run_dir / "summary.json").read_text())
                           ["train_seconds"]), 1)
    except (OSError, ValueError, KeyError):
        return float(load_checkpoint(run_dir / FINAL)["train_seconds"])


def drop_replays(run_dir: Path) -> None:
    """A finished trial's replay dumps (only an unfinished run resumes from them)."""
    for dump in (run_dir / "checkpoints").glob("replay_*"):
        shutil.rmtree(dump, ignore_errors=True)


# --- the score ------------------------------------------------------------------------------
_EVAL_LOCK = threading.Lock()  # one evaluation at a time: it seeds torch's global generator


def validation(run_dir: Path, episodes: int, seed: int, device: str = "cpu") -> dict:
    """The final checkpoint's greedy evaluation on validation episodes, kept in
    ``RUN/validation.json`` (read back when its episodes and seed match)."""
    path = run_dir / VALIDATION
    want = {"checkpoint": FINAL, "val_episodes": episodes, "val_seed": seed}
    if path.is_file():
        kept = json.loads(path.read_text())
        if {k: kept.get(k) for k in want} == want:
            return kept
    with _EVAL_LOCK:
        frames, summary = evaluate_checkpoint(run_dir / FINAL, episodes, seed, device)
    out = {**want, "frames": frames,
           **{k: summary[k] for k in ("coverage_final_mean", "coverage_100_mean",
                                      "repaired_mean", "coverage_final_ci95")}}
    tmp = path.with_suffix(".tmp")
    tmp.write_text(json.dumps(out, indent=2))
    os.replace(tmp, path)
    return out


def evaluate_checkpoint(path: Path, episodes: int, seed: int, device: str) -> tuple[int, dict]:
    """``(frames, summary)`` of a checkpoint's greedy evaluation, as ``ergn_rl.select`` runs
    it on each candidate."""
    ckpt = load_checkpoint(path, map_location=device)
    scenario = scenario_fields(config_of(ckpt).env)
    policy, primers = policy_from_checkpoint(ckpt, scenario, device)
    torch.manual_seed(seed)
    result = evaluate_policy(policy, scenario, episodes=episodes, seed=seed, device=device,
                             primers=primers)
    return int(ckpt["counters"]["frames"]), result.summary()

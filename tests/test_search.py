"""python -m ergn_rl.search: the distribution syntax, ``n_trials`` as the study's total, an
interrupted trial retried in its own directory and resumed, bad input in one line before any
work, one tiny search end to end, and ``eval.seed``."""

from __future__ import annotations

import csv
import json
import shutil
from dataclasses import replace
from pathlib import Path
from types import SimpleNamespace

import pytest
import yaml
from omegaconf import OmegaConf

optuna = pytest.importorskip("optuna", reason="pip install ergn_rl[search]")
from optuna.distributions import (  # noqa: E402
    CategoricalDistribution,
    FloatDistribution,
    IntDistribution,
)
from optuna.trial import TrialState  # noqa: E402

from ergn_rl import search as entry  # noqa: E402
from ergn_rl.config import ConfigError  # noqa: E402
from ergn_rl.select import VALIDATION_SEED  # noqa: E402
from ergn_rl.training import search as S  # noqa: E402
from ergn_rl.training import search_trial as T  # noqa: E402
from ergn_rl.training.experiment import Experiment  # noqa: E402
from ergn_rl.training.search_space import FORMS, as_override, parse_distribution  # noqa: E402
from tests.conftest import ROOT, TINY, compose, run_cli  # noqa: E402

FORMS_CASES = [
    ("replay.batch_size", "choice(32, 64, 128)", False, CategoricalDistribution([32, 64, 128])),
    ("algo", "dgn,ergn", False, CategoricalDistribution(["dgn", "ergn"])),
    ("explore.guide", "choice('random', frontier)", False,
     CategoricalDistribution(["random", "frontier"])),
    ("loop.updates_per_batch", "range(4, 12, 4)", True, IntDistribution(4, 12, step=4)),
    ("td.gamma", "range(0.9, 0.99, 0.03)", False, FloatDistribution(0.9, 0.99, step=0.03)),
    ("td.gamma", "interval(0.8, 0.999)", False, FloatDistribution(0.8, 0.999)),
    ("optim.lr", "tag(log, interval(1e-5, 1e-2))", False,
     FloatDistribution(1e-5, 1e-2, log=True)),
    ("td.hard_update_interval", "interval(50, 5000)", True, IntDistribution(50, 5000)),
    ("td.hard_update_interval", "tag(log, interval(50, 5000))", True,
     IntDistribution(50, 5000, log=True)),
    ("loop.updates_per_batch", "tag(log, range(5, 100))", True, IntDistribution(5, 100, log=True)),
]


@pytest.mark.parametrize("field,text,integer,expected", FORMS_CASES,
                         ids=[c[1] for c in FORMS_CASES])
def test_every_form_of_the_sweeper_syntax_is_an_optuna_distribution(field, text, integer,
                                                                     expected):
    assert parse_distribution(field, text, integer) == expected


@pytest.mark.parametrize("text,integer", [("0.95", False), ("interval(0.8, ", False),
                                          ("tag(sqrt, interval(1, 2))", False),
                                          ("tag(log, choice(1, 2))", False),
                                          ("choice([1], [2])", False),
                                          ("interval(1.5, 7.5)", True),
                                          ("tag(log, interval(0, 1))", False)])
def test_a_bad_distribution_is_one_line_naming_the_field_and_the_forms(text, integer):
    with pytest.raises(ConfigError) as err:
        parse_distribution("td.gamma", text, integer)
    message = str(err.value)
    assert "\n" not in message and message.startswith("invalid config: params.td.gamma=")
    assert message.endswith(FORMS)


@pytest.mark.parametrize("value", [0.97, 1e-05, 128, True, None, "frontier", "a b", "it's"])
def test_a_drawn_value_is_a_train_override_hydra_reads_back(value):
    from hydra.core.override_parser.overrides_parser import OverridesParser

    parsed = OverridesParser.create().parse_override(as_override("x.y", value))
    assert parsed.key_or_group == "x.y" and parsed.value() == value


def test_the_command_line_is_translated_for_hydra():
    argv = entry.translate_argv(["space=paper_open", "params.optim.lr=tag(log, interval(1e-5, "
                                 "1e-2))", "~params.td.gamma", "algo=dgn", "env.uavs=5",
                                 "n_trials=4", "hydra.run.dir=x", "--cfg", "job"])
    assert argv == ["space=paper_open", "++params.optim.lr='tag(log, interval(1e-5, 1e-2))'",
                    "++params.td.gamma=null", "fixed=['algo=dgn','env.uavs=5']",
                    "n_trials=4", "hydra.run.dir=x", "--cfg", "job"]


def _holds(dist, value) -> bool:
    if isinstance(dist, CategoricalDistribution):
        return value in dist.choices
    return dist.low <= value <= dist.high


def test_paper_open_searches_the_open_choices_and_keeps_the_method_fixed(tmp_path):
    cfg = compose([], "search")
    plan = S.plan_search(cfg, tmp_path)
    assert set(plan.distributions) == {
        "td.gamma", "reward.scale", "explore.eps_init", "explore.eps_end", "explore.eps_frames",
        "td.hard_update_interval", "optim.lr", "replay.batch_size", "loop.updates_per_batch",
        "replay.buffer_size"}
    # every published value the ranges must hold, recipe=paper's own included
    for field, value in {"td.gamma": 0.99, "explore.eps_init": 1.0, "explore.eps_end": 0.1,
                         "optim.lr": 2.5e-4, "td.hard_update_interval": 10_000,
                         "replay.batch_size": 32, "explore.eps_frames": 400_000}.items():
        assert _holds(plan.distributions[field], value), field
    train = compose(list(plan.base))
    assert (train.algo.name, train.recipe_name, train.loop.total_frames) == (
        "ergn_lstm", "paper", 800_000)
    assert (train.td.n_step, train.td.target_update, train.explore.guide, train.reward.team,
            train.reward.rescuer_bonus, train.env.beacon_radius) == (1, "hard", "random", 0, 0, 0)
    assert plan.n_trials == 30 and plan.val_seed == VALIDATION_SEED and plan.seed_offset == 1000


# --- the loop, with a fake trial --------------------------------------------------------------
def _plan(tmp_path: Path, n_trials: int, jobs: int = 2) -> S.SearchPlan:
    dists = {"x": FloatDistribution(0.0, 1.0), "k": IntDistribution(1, 4)}
    return S.SearchPlan(tmp_path / "sweep", "small", ("algo=dqn",), {}, dists, n_trials, jobs, 1,
                        0, 1000, 2, 777, False, False, "cpu")


def _fake_trial(plan, trial):
    trial.set_user_attr("train_seconds", 1.0)
    return trial.params["x"] * trial.params["k"]


def test_n_trials_is_the_total_a_rerun_runs_only_the_remainder(tmp_path, monkeypatch):
    monkeypatch.setattr(S, "run_trial", _fake_trial)
    S.run_search(_plan(tmp_path, 3))
    study = S.open_study(tmp_path / "sweep")
    assert S.completed(study) == 3 and len(study.trials) == 3
    S.run_search(_plan(tmp_path, 5))
    S.run_search(_plan(tmp_path, 5))  # nothing left
    study = S.open_study(tmp_path / "sweep")
    assert [t.state for t in study.trials] == [TrialState.COMPLETE] * 5
    # a rerun draws on: its random start-up trials do not repeat the first run's
    assert len({tuple(sorted(t.params.items())) for t in study.trials}) == 5
    sweep = tmp_path / "sweep"
    with open(sweep / "trials.csv") as fh:
        rows = list(csv.DictReader(fh))
    assert [int(r["number"]) for r in rows] == [0, 1, 2, 3, 4] and {"x", "k"} <= set(rows[0])
    best = yaml.safe_load((sweep / "best.yaml").read_text())
    assert best["value"] == pytest.approx(study.best_value, abs=1e-3)
    assert best["overrides"] == [as_override(k, v) for k, v in study.best_params.items()]
    assert (sweep / "importance.csv").is_file() and (sweep / "slice.png").stat().st_size > 1000


def test_a_trial_a_killed_search_left_running_resumes_in_its_own_directory(tmp_path,
                                                                           monkeypatch):
    plan = _plan(tmp_path, 2, jobs=1)
    study = S.open_study(plan.sweep_dir)
    killed = study.ask(plan.distributions)   # RUNNING when the search was killed
    killed.set_user_attr("dir", killed.number)
    run = plan.sweep_dir / "trials" / str(killed.number)
    (run / "checkpoints" / "replay_000000400").mkdir(parents=True)
    (run / "checkpoints" / "last.pt").write_bytes(b"state at 400 frames")
    # trial 1 is the retry (in trials/0); trial 2 is new, its folder holds a run without its
    # loop state
    (plan.sweep_dir / "trials" / "2").mkdir()
    commands = []

    def fake_launch(cmd, log_path, threads):
        commands.append(cmd[3:])
        run_dir = Path(next(a for a in cmd if a.startswith("hydra.run.dir=")).split("=", 1)[1])
        (run_dir / "checkpoints").mkdir(exist_ok=True)
        (run_dir / T.FINAL).write_bytes(b"")
        return 0

    monkeypatch.setattr(T, "launch", fake_launch)
    monkeypatch.setattr(T, "validation", lambda run_dir, *a: {
        "coverage_final_mean": 1.0, "val_episodes": 2, "val_seed": 777, "repaired_mean": 0.0})
    monkeypatch.setattr(T, "load_checkpoint", lambda path: {"config": "seed: 1000\n"})
    monkeypatch.setattr(T, "train_seconds", lambda run_dir: 2.0)
    # (loop_state.resumable reads last.pt; here a stand-in file: its replay dump decides)
    monkeypatch.setattr(T, "resumable", lambda run_dir: any(run_dir.glob("checkpoints/replay_*")))
    S.run_search(plan)

    assert commands[0] == [f"resume={run}", "threads=1", "eval.episodes=0",
                           "loop.progress=lines", f"hydra.run.dir={run}"]
    assert commands[1][0] == "algo=dqn" and "seed=1002" in commands[1]
    trials = S.open_study(plan.sweep_dir).trials
    assert [t.state for t in trials] == [TrialState.FAIL, TrialState.COMPLETE,
                                         TrialState.COMPLETE]
    retry = trials[1]
    assert retry.user_attrs["dir"] == 0 and retry.user_attrs["retry_of"] == 0
    assert retry.params == trials[0].params
    assert any(p.name.startswith("2.unfinished.") for p in (plan.sweep_dir / "trials").iterdir())


def test_a_kept_copy_outlives_the_sweep_folder(tmp_path, monkeypatch):
    """keep_copy: the study is copied after every trial; a lost sweep folder (another machine)
    starts from the copy and runs only the remainder."""
    monkeypatch.setattr(S, "run_trial", _fake_trial)
    kept = tmp_path / "kept" / "optuna.db"
    plan = replace(_plan(tmp_path, 2, jobs=1), keep_copy=kept)
    S.run_search(plan)
    first = [t.params for t in S.open_study(plan.sweep_dir).trials]
    copied = optuna.load_study(study_name="search", storage=f"sqlite:///{kept}")
    assert [t.params for t in copied.trials] == first and S.completed(copied) == 2
    shutil.rmtree(plan.sweep_dir)
    S.run_search(replace(plan, n_trials=3))
    trials = S.open_study(plan.sweep_dir).trials
    assert [t.params for t in trials[:2]] == first and S.completed(S.open_study(
        plan.sweep_dir)) == 3
    assert S.completed(optuna.load_study(study_name="search", storage=f"sqlite:///{kept}")) == 3
    assert not S.restore_copy(plan)  # a folder with its own study keeps it


def test_a_folder_continues_only_its_own_search(tmp_path, monkeypatch):
    monkeypatch.setattr(S, "run_trial", _fake_trial)
    plan = _plan(tmp_path, 1)
    S.run_search(plan)
    for other in (replace(plan, base=("algo=dgn",)), replace(plan, texts={"x": "choice(1, 2)"})):
        with pytest.raises(ConfigError, match=r"the study in .* searches (base|params)="):
            S.check_same_search(other)
    S.run_search(replace(plan, n_trials=2))  # the same search goes on
    assert S.completed(S.open_study(plan.sweep_dir)) == 2


def test_an_interrupted_trial_is_retried_and_a_failed_one_is_not(tmp_path, monkeypatch):
    plan = _plan(tmp_path, 2, jobs=1)
    outcomes = iter([S.TrialInterrupted("stopped"), None, None])

    def flaky(plan, trial):
        error = next(outcomes)
        if error:
            raise error
        return 1.0

    monkeypatch.setattr(S, "run_trial", flaky)
    with pytest.raises(S.TrialInterrupted):
        S.run_search(replace(plan, n_trials=1))
    S.run_search(plan)
    trials = S.open_study(plan.sweep_dir).trials
    assert trials[0].state == TrialState.FAIL and trials[0].user_attrs["interrupted"]
    assert trials[1].user_attrs["retry_of"] == 0 and S.completed(S.open_study(
        plan.sweep_dir)) == 2

    monkeypatch.setattr(S, "run_trial", lambda plan, trial: (_ for _ in ()).throw(
        S.TrialFailed("trial 3 failed (exit status 1): see its log")))
    with pytest.raises(S.TrialFailed):
        S.run_search(replace(plan, n_trials=3))
    with pytest.raises(S.TrialFailed):
        S.run_search(replace(plan, n_trials=3))
    trials = S.open_study(plan.sweep_dir).trials
    assert [t.user_attrs.get("retry_of") for t in trials[-2:]] == [None, None]


# --- the command line -------------------------------------------------------------------------
@pytest.mark.parametrize("args,names", [
    (["space=nope"], "space='nope'; allowed: paper_open | small"),
    (["params.td.nope=interval(0, 1)"], "params.td.nope: not a field"),
    (["params.td.gamma=interval(0.5, 1.5)"], "params.td.gamma='interval(0.5, 1.5)' reaches 1.5"),
    (["params.td.gamma=0.9"], "params.td.gamma='0.9' is one value"),
    (["seed=3"], "invalid config: seed=3"),
    (["algo=nope"], "invalid config: algo='nope'"),
    (["val_seed=12345"], "val_seed=12345"),
    (["report_only=true"], "no study in"),
])
def test_bad_input_is_one_line_before_any_work(args, names, tmp_path):
    sweep = tmp_path / "sweep"
    proc = run_cli("ergn_rl.search", [*args, f"hydra.run.dir={sweep}"], check=False, timeout=60)
    assert proc.returncode == 2 and proc.stderr.count("\n") == 1, proc.stderr
    assert names in proc.stderr
    assert not sweep.exists() or not any(sweep.iterdir())


@pytest.mark.slow
def test_a_tiny_search_end_to_end(tmp_path):
    sweep = tmp_path / "sweep"
    run_cli("ergn_rl.search", ["space=small", "n_trials=2", "val_episodes=2",
                               f"hydra.run.dir={sweep}"], timeout=240)
    for name in ("optuna.db", "trials.csv", "best.yaml"):
        assert (sweep / name).is_file(), name
    with open(sweep / "trials.csv") as fh:
        rows = list(csv.DictReader(fh))
    assert [r["state"] for r in rows] == ["COMPLETE", "COMPLETE"]
    for r in rows:
        run = sweep / "trials" / r["dir"]
        assert (run / "checkpoints" / "final.pt").is_file()
        assert not list((run / "checkpoints").glob("replay_*"))  # dropped once finished
        kept = json.loads((run / "validation.json").read_text())
        assert (kept["val_episodes"], kept["val_seed"]) == (2, VALIDATION_SEED)
        assert float(r["value"]) == pytest.approx(kept["coverage_final_mean"], abs=1e-3)
        assert int(r["seed"]) == 1000 + int(r["dir"]) and float(r["train_seconds"]) > 0
        assert OmegaConf.load(run / "config.yaml").eval.episodes == 0
    best = yaml.safe_load((sweep / "best.yaml").read_text())
    assert best["value"] == max(float(r["value"]) for r in rows)


# --- eval.seed ----------------------------------------------------------------------------------
def test_eval_seed_default_keeps_seed_plus_10000():
    assert compose([]).eval.seed is None
    for cfg, seed in ((OmegaConf.create({"seed": 3, "eval": {"seed": None}}), 10_003),
                      (OmegaConf.create({"seed": 3, "eval": {"episodes": 4}}), 10_003),
                      (OmegaConf.create({"seed": 3, "eval": {"seed": 777}}), 777)):
        assert Experiment.eval_seed(SimpleNamespace(cfg=cfg)) == seed


def test_eval_seed_sets_the_end_of_training_episodes(tmp_path):
    from ergn_rl.training.loop import train

    run = tmp_path / "run"
    summary = train(compose([*TINY, "algo=dqn", "loop.total_frames=800", "eval.episodes=3",
                             "eval.seed=777", "logger=none"]), run)
    frames, validation = T.evaluate_checkpoint(run / T.FINAL, 3, 777, "cpu")
    assert summary["eval"]["coverage_final_mean"] == validation["coverage_final_mean"]
    _, other = T.evaluate_checkpoint(run / T.FINAL, 3, 10_000, "cpu")
    assert summary["eval"]["episodes"] == 3 and frames == 800
    assert other["coverage_final_mean"] != validation["coverage_final_mean"] or \
        other["repaired_mean"] != validation["repaired_mean"]




# --- scripts/paper_ceiling_section.py -----------------------------------------------------------
def test_the_paper_ceiling_section_reads_a_search_and_its_confirmation(tmp_path):
    import importlib.util

    spec = importlib.util.spec_from_file_location(
        "paper_ceiling_section", ROOT / "scripts" / "paper_ceiling_section.py")
    section = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(section)
    sweep, runs = tmp_path / "sweep", tmp_path / "runs"
    sweep.mkdir()
    (sweep / "trials.csv").write_text(
        "number,state,value,dir,seed,train_seconds,wall_seconds,retry_of,td.gamma\n"
        "0,COMPLETE,410.5,0,1000,3600,3700,,0.95\n1,FAIL,,1,1001,,,,0.9\n"
        "2,COMPLETE,520.25,1,1001,7200,7300,1,0.9\n")
    (sweep / "best.yaml").write_text(yaml.safe_dump({
        "dir": "trials/1", "value": 520.25, "objective": "mean cells", "overrides":
        ["td.gamma=0.9"]}))
    (sweep / "importance.csv").write_text("param,importance\ntd.gamma,1.0\n")
    for algo, seed, cells in (("dqn", 0, 310.0), ("dqn", 1, 330.0), ("ergn_lstm", 0, 590.0)):
        run = runs / f"c_{algo}_paper_tuned_s{seed}"
        run.mkdir(parents=True)
        (run / "evaluation_summary.json").write_text(json.dumps({"coverage_final_mean": cells}))
    text = section.section(sweep, runs)
    assert "| 1 | 520.2 | 120 | 0.9 |" in text and "| 0 | 410.5 | 60 | 0.95 |" in text
    assert text.index("| 1 | 520.2") < text.index("| 0 | 410.5")  # best first
    assert "1 trial(s) did not complete" in text and "3.0 hours of training" in text
    assert "td.gamma=0.9" in text and "| `td.gamma` | 1.00 |" in text
    assert "| dqn | 2 | 320.0 ± " in text and "| ~300 | yes |" in text
    assert "| ergn_lstm | 1 | 590.0 | 590 | ~600 | no (-10) |" in text
    doc = tmp_path / "results.md"
    doc.write_text("a\n<!-- paper_ceiling:start -->\nold\n<!-- paper_ceiling:end -->\nb\n")
    assert section.inject("new\n", doc)
    assert doc.read_text() == ("a\n<!-- paper_ceiling:start -->\nnew\n"
                               "<!-- paper_ceiling:end -->\nb\n")


def test_a_folder_in_use_by_another_search_is_one_line(tmp_path):
    from ergn_rl.training.run_dir import exclusive_run_dir

    sweep = tmp_path / "sweep"
    with exclusive_run_dir(sweep, resume=True):  # as a running search holds it
        proc = run_cli("ergn_rl.search", ["space=small", f"hydra.run.dir={sweep}"], check=False,
                       timeout=60)
    assert proc.returncode == 2 and proc.stderr.count("\n") == 1, proc.stderr
    assert f"run directory {sweep} is in use by pid" in proc.stderr
    assert sorted(p.name for p in sweep.iterdir()) == [".lock"]


@pytest.mark.parametrize("code,final,outcome", [(0, True, None), (-15, True, None),
                                                (0, False, S.TrialInterrupted),
                                                (-9, False, S.TrialInterrupted),
                                                (1, False, S.TrialFailed)])
def test_a_training_s_exit_decides_the_trial(code, final, outcome, tmp_path, monkeypatch):
    def fake_launch(cmd, log_path, threads):
        if final:
            (log_path.parent / "checkpoints").mkdir()
            (log_path.parent / T.FINAL).write_bytes(b"")
        return code

    monkeypatch.setattr(T, "launch", fake_launch)
    run = tmp_path / "trials" / "0"
    if outcome is None:
        T.train_trial(_plan(tmp_path, 1), {"x": 0.5}, 0, run)
        return
    with pytest.raises(outcome) as err:
        T.train_trial(_plan(tmp_path, 1), {"x": 0.5}, 0, run)
    if outcome is S.TrialFailed:
        assert str(err.value) == f"trial 0 failed (exit status 1): see {run / T.LOG}"


def test_a_trial_waits_for_a_training_that_outlived_its_search(tmp_path):
    import fcntl
    import os
    import threading
    import time

    run = tmp_path / "trials" / "0"
    run.mkdir(parents=True)
    fd = os.open(run / ".lock", os.O_RDWR | os.O_CREAT)
    fcntl.flock(fd, fcntl.LOCK_EX)  # the orphaned training's hold
    threading.Timer(0.3, os.close, [fd]).start()
    start = time.perf_counter()
    T.wait_until_free(run, poll_s=0.05)
    assert time.perf_counter() - start >= 0.3
    fd = os.open(run / ".lock", os.O_RDWR)
    fcntl.flock(fd, fcntl.LOCK_EX)
    T.STOP.set()  # a stopping search does not wait
    try:
        with pytest.raises(S.TrialInterrupted):
            T.wait_until_free(run, poll_s=0.05)
    finally:
        T.STOP.clear()
        os.close(fd)

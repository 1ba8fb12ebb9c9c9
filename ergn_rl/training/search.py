"""A recorded search over a training config's choices, on Optuna's own API.

``python -m ergn_rl.search space=paper_open`` (the entry point, :mod:`ergn_rl.search`) builds a
:class:`SearchPlan` here and runs :func:`run_search`:

| piece        | what                                                                      |
|--------------|---------------------------------------------------------------------------|
| the space    | ``conf/search_space/<space>.yaml``: ``base`` (fixed train overrides) and  |
|              | ``params`` (field -> distribution, in Hydra's Optuna sweeper syntax)      |
| the study    | ``SWEEP/optuna.db`` (SQLite), TPE with a seed, maximised, ``load_if_exists`` |
| a trial      | ``python -m ergn_rl.train`` into ``SWEEP/trials/<n>``, one subprocess     |
|              | (:mod:`ergn_rl.training.search_trial`)                                   |
| its score    | mean cells at the last step of ``checkpoints/final.pt`` over validation  |
|              | episodes (``val_episodes``, ``val_seed``: ergn_rl.select's 777)           |
| resume       | ``n_trials`` is the study's total; a trial a dead search left unfinished |
|              | is retried in its own directory and resumes there exactly               |
| keep_copy    | the study copied there after every trial (SQLite's backup, then a rename);|
|              | a sweep folder without ``optuna.db`` starts from that copy (another       |
|              | machine, a lost folder: its trials restart, its finished ones stay)      |

The tables and plots of a study are :mod:`ergn_rl.training.search_report`'s.
"""

from __future__ import annotations

import logging
import os
import sqlite3
from concurrent.futures import FIRST_COMPLETED, ThreadPoolExecutor, wait
from pathlib import Path

import torch
import yaml
from omegaconf import DictConfig, OmegaConf

from ergn_rl.config import ConfigError, conf_dir, resolve_device, validate_training_config
from ergn_rl.config.cli import compose_command, hydra_errors_in_one_line
from ergn_rl.config.compose import group_options
from ergn_rl.config.schema import SEARCH_FIELDS, check_fields
from ergn_rl.training.search_plan import SearchPlan
from ergn_rl.training.search_report import write_report
from ergn_rl.training.search_space import as_override, corner_values, flatten, parse_distribution
from ergn_rl.training.search_trial import (
    STOP,
    TrialFailed,
    TrialInterrupted,
    run_trial,
    stop_on_signals,
    trial_dir_number,
)

log = logging.getLogger("ergn_rl")

#: train fields the search sets for every trial, refused as fixed overrides
SEARCH_OWNED = ("seed", "resume", "overwrite")


# --- the plan: the space, the command line, every check before work -----------------------
def load_space(name: str) -> tuple[list[str], dict]:
    """``(base, params)`` of ``conf/search_space/<name>.yaml``; an unknown name is one line."""
    options = group_options("search_space")
    if name not in options:
        raise ConfigError(f"invalid config: space={name!r}; allowed: " + " | ".join(options))
    data = yaml.safe_load((conf_dir() / "search_space" / f"{name}.yaml").read_text()) or {}
    if set(data) - {"base", "params"} or not isinstance(data.get("base", []), list):
        raise ConfigError(f"invalid search space conf/search_space/{name}.yaml: allowed keys: "
                          "base (a list of train overrides), params (field: distribution)")
    return [str(o) for o in data.get("base") or []], flatten(data.get("params") or {})


def plan_search(cfg: DictConfig, sweep_dir: str | Path) -> SearchPlan:
    """The search's fields, space and distributions checked, and the trials' training config
    composed and validated at every end of every range (one-line :class:`ConfigError`)."""
    check_fields(cfg, SEARCH_FIELDS)
    check_val_seed(int(cfg.val_seed))
    base, texts = load_space(str(cfg.space))
    fixed = [str(o) for o in cfg.fixed]
    texts.update(flatten(OmegaConf.to_container(cfg.params)))
    texts = {k: v for k, v in texts.items() if v is not None}  # ~params.F: not searched
    check_fixed(fixed, texts)
    train_cfg = compose_train([*base, *fixed])
    validate_training_config(train_cfg)
    dists = {}
    for field, text in texts.items():
        value = OmegaConf.select(train_cfg, field, default=None)
        dists[field] = parse_distribution(field, text, integer=isinstance(value, int)
                                          and not isinstance(value, bool))
        check_param(train_cfg, field, text, dists[field])
    return SearchPlan(Path(sweep_dir), str(cfg.space), (*base, *fixed), texts, dists,
                      int(cfg.n_trials), int(cfg.jobs), int(cfg.threads), int(cfg.sampler_seed),
                      int(cfg.seed_offset), int(cfg.val_episodes), int(cfg.val_seed),
                      bool(cfg.keep_replay), bool(cfg.report_only),
                      str(resolve_device(train_cfg.device)),
                      Path(cfg.keep_copy) if cfg.get("keep_copy") else None)


def compose_train(overrides: list[str]) -> DictConfig:
    """The config ``python -m ergn_rl.train OVERRIDES`` trains with, from outside Hydra or
    from inside a Hydra task (whose initialised Hydra composes it)."""
    from hydra import compose
    from hydra.core.global_hydra import GlobalHydra

    if not GlobalHydra.instance().is_initialized():
        return compose_command(overrides)
    with hydra_errors_in_one_line():
        return compose(config_name="config", overrides=list(overrides))


def check_val_seed(seed: int) -> None:
    """Validation episodes must not be the test episodes (``ergn_rl.evaluate``'s seed)."""
    test_seed = yaml.safe_load((conf_dir() / "evaluate.yaml").read_text())["seed"]
    if seed == test_seed:
        raise ConfigError(f"invalid config: val_seed={seed}; allowed: an integer >= 0 other "
                          f"than the test seed {test_seed} (ergn_rl.select's 777 by default)")


def check_fixed(fixed: list[str], dists: dict) -> None:
    """Fixed overrides may not set what the search sets, nor a searched field."""
    for item in fixed:
        key = item.split("=", 1)[0].lstrip("+~")
        if key in SEARCH_OWNED:
            raise ConfigError(f"invalid config: {item}; allowed: not set for a search (it "
                              "sets each trial's seed, seed_offset + trial number, and its "
                              "own run directories)")
        if key in dists:
            raise ConfigError(f"invalid config: {item} is fixed and searched "
                              f"(params.{key}); allowed: one of the two")


def check_param(train_cfg: DictConfig, field: str, text: str, dist) -> None:
    """``field`` is a leaf of the training config (or a config group) and every end of its
    range is a value the trainer accepts."""
    if (conf_dir() / field).is_dir():
        allowed = group_options(field)
        bad = [v for v in corner_values(dist) if v not in allowed]
        if bad:
            raise ConfigError(f"invalid config: params.{field}={text!r}: {bad[0]!r} is not a "
                              f"{field} option; allowed: " + " | ".join(allowed))
        return
    value = OmegaConf.select(train_cfg, field, default="<absent>")
    if value == "<absent>" or OmegaConf.is_config(value):
        raise ConfigError(f"invalid config: params.{field}: not a field of the training "
                          "config; allowed: a field of conf/config.yaml or a recipe "
                          "(e.g. params.td.gamma, params.optim.lr)")
    for corner in corner_values(dist):
        OmegaConf.update(train_cfg, field, corner, merge=False)
        try:
            validate_training_config(train_cfg)
        except ConfigError as err:
            raise ConfigError(f"invalid config: params.{field}={text!r} reaches {corner!r}, "
                              f"which training refuses ({err})") from None
        finally:
            OmegaConf.update(train_cfg, field, value, merge=False)


# --- the study ------------------------------------------------------------------------------
def open_study(sweep_dir: Path, sampler_seed: int = 0, create: bool = True):
    """The study kept in ``SWEEP/optuna.db`` (created, or loaded as it was: Optuna's
    ``create_study(load_if_exists=True)``, without its note on stderr)."""
    import optuna

    db = Path(sweep_dir).resolve() / "optuna.db"
    if not create and not db.is_file():
        raise FileNotFoundError(f"no study in {sweep_dir} (optuna.db); run the search first "
                                "or give its folder as hydra.run.dir=")
    db.parent.mkdir(parents=True, exist_ok=True)
    storage = optuna.storages.RDBStorage(f"sqlite:///{db}",
                                         engine_kwargs={"connect_args": {"timeout": 60}})
    try:
        study = optuna.load_study(study_name="search", storage=storage)
    except KeyError:  # a new storage
        study = optuna.create_study(study_name="search", storage=storage, direction="maximize")
    # seeded by the trials already there: a resumed search draws on from where it stopped
    # (reseeded with sampler_seed alone, its random start-up trials would repeat the first ones)
    study.sampler = optuna.samplers.TPESampler(seed=sampler_seed + len(study.trials))
    return study


def restore_copy(plan: SearchPlan) -> bool:
    """A sweep folder without a study starts from ``plan.keep_copy`` when it exists."""
    db = plan.sweep_dir / "optuna.db"
    if plan.keep_copy is None or db.is_file() or not plan.keep_copy.is_file():
        return False
    db.parent.mkdir(parents=True, exist_ok=True)
    save_copy(plan.keep_copy, db)
    log.info("search %s: the study starts from its kept copy %s", plan.sweep_dir, plan.keep_copy)
    return True


def save_copy(src: Path, dst: Path) -> None:
    """``src`` (a live SQLite study) to ``dst``, consistent (SQLite's online backup) and
    atomic (written beside it, then renamed over it)."""
    dst.parent.mkdir(parents=True, exist_ok=True)
    tmp = dst.with_name(f".{dst.name}.tmp")
    with sqlite3.connect(src) as a, sqlite3.connect(tmp) as b:
        a.backup(b)
    b.close()
    a.close()
    os.replace(tmp, dst)


def what_is_searched(plan: SearchPlan) -> dict:
    """The fixed overrides and the distributions: what a study's trials mean."""
    return {"base": list(plan.base), "params": dict(plan.texts)}


def check_same_search(plan: SearchPlan) -> None:
    """A sweep folder's study continues only the search it was made for (its trials would
    mean something else): a changed fixed override or distribution is one line."""
    if not (plan.sweep_dir / "optuna.db").is_file():
        return
    made = open_study(plan.sweep_dir, create=False).user_attrs.get("searched")
    now = what_is_searched(plan)
    for key in ("base", "params"):
        if made is not None and made[key] != now[key]:
            raise ConfigError(f"invalid config: the study in {plan.sweep_dir} searches "
                              f"{key}={made[key]}, this command {now[key]}; allowed: the "
                              "same search, or another folder (hydra.run.dir=)")


def completed(study) -> int:
    from optuna.trial import TrialState

    return len(study.get_trials(deepcopy=False, states=(TrialState.COMPLETE,)))


def retry_interrupted(study) -> list[int]:
    """Queue again every trial a stopped search left unfinished, with its parameters and its
    directory: trials still RUNNING (the search was killed; no other search holds the folder's
    lock, so none is alive) and trials marked ``interrupted``. Returns their numbers."""
    from optuna.trial import TrialState

    trials = study.get_trials(deepcopy=False)
    retried = {t.user_attrs.get("retry_of") for t in trials}
    out = []
    for t in trials:
        stale = t.state == TrialState.RUNNING
        if t.number in retried or not (stale or (t.state == TrialState.FAIL
                                                 and t.user_attrs.get("interrupted"))):
            continue
        if stale:
            study._storage.set_trial_state_values(t._trial_id, TrialState.FAIL)
        study.enqueue_trial(t.params, user_attrs={"dir": trial_dir_number(t),
                                                  "retry_of": t.number})
        out.append(t.number)
    return out


# --- the loop -------------------------------------------------------------------------------

def run_search(plan: SearchPlan) -> float:
    """Run the study to ``plan.n_trials`` completed trials (only the remainder when it
    exists), ``plan.jobs`` at a time; returns the best value (NaN if none). The tables and
    plots are written whatever happens; a stop or a failed trial raises after."""
    import optuna

    optuna.logging.disable_default_handler()  # Optuna's lines go where ours go (search.log)
    optuna.logging.enable_propagation()
    restore_copy(plan)
    check_same_search(plan)
    study = open_study(plan.sweep_dir, plan.sampler_seed)
    study.set_user_attr("searched", what_is_searched(plan))
    again = retry_interrupted(study)
    todo = max(0, plan.n_trials - completed(study))
    log.info("search %s: %d of %d trials completed, %d to run (%d retried: %s)", plan.sweep_dir,
             completed(study), plan.n_trials, todo, len(again), again)
    threads = torch.get_num_threads()
    torch.set_num_threads(plan.threads)  # the validation episodes' threads
    STOP.clear()
    try:
        with stop_on_signals():
            errors = run_trials(study, plan, todo)
    finally:
        torch.set_num_threads(threads)
        write_report(study, plan.sweep_dir)
    failed = [e for e in errors if not isinstance(e, TrialInterrupted)]
    if failed:
        raise failed[0]
    if errors or STOP.is_set():
        raise TrialInterrupted(f"search stopped; run the same command again to resume "
                               f"({completed(study)} of {plan.n_trials} trials completed)")
    return best_value(study)


def run_trials(study, plan: SearchPlan, todo: int) -> list[Exception]:
    """Ask, train and tell ``todo`` trials, ``plan.jobs`` at a time. Sampling happens here, in
    one thread, so the seeded sampler sees the trials in the order they are told. Returns
    the errors of the trials that did not complete (no new trial starts after a failure)."""
    running, errors, started = {}, [], 0

    def may_start() -> bool:
        return started < todo and not STOP.is_set() and not any(
            not isinstance(e, TrialInterrupted) for e in errors)

    with ThreadPoolExecutor(max_workers=plan.jobs) as pool:
        while running or may_start():
            while len(running) < plan.jobs and may_start():
                trial = study.ask(plan.distributions)
                trial.set_user_attr("dir", trial_dir_number(trial))
                running[pool.submit(run_trial, plan, trial)] = trial
                started += 1
            done, _ = wait(running, return_when=FIRST_COMPLETED)
            for future in done:
                error = tell(study, running.pop(future), future)
                if error is not None:
                    errors.append(error)
                if plan.keep_copy is not None:
                    save_copy(plan.sweep_dir / "optuna.db", plan.keep_copy)
    return errors


def tell(study, trial, future) -> Exception | None:
    """Record a finished trial: its value, or FAIL (``interrupted`` when a rerun should
    retry it). Returns its error, if any."""
    from optuna.trial import TrialState

    error = future.exception()
    if error is None:
        study.tell(trial, future.result())
        log.info("trial %d (trials/%d): %.1f cells; %s", trial.number, trial_dir_number(trial),
                 future.result(), " ".join(as_override(k, v) for k, v in trial.params.items()))
        return None
    if isinstance(error, TrialInterrupted):
        trial.set_user_attr("interrupted", True)
    else:
        trial.set_user_attr("error", str(error).splitlines()[0] if str(error) else repr(error))
    study.tell(trial, state=TrialState.FAIL)
    log.warning("trial %d: %s", trial.number, error)
    return error


def best_value(study) -> float:
    try:
        return float(study.best_value)
    except ValueError:  # no completed trial
        return float("nan")


__all__ = ["SearchPlan", "TrialFailed", "TrialInterrupted", "open_study", "plan_search",
           "restore_copy", "run_search", "save_copy"]

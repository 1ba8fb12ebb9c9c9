"""Search a training config's choices: ``python -m ergn_rl.search space=paper_open``.

    python -m ergn_rl.search space=paper_open                        # 30 trials, 2 at a time
    python -m ergn_rl.search space=paper_open algo=dgn 'params.algo.hidden=choice(64, 128)'
    python -m ergn_rl.search space=paper_open report_only=true       # tables and plots only

A TPE study kept in ``SWEEP/optuna.db`` (``hydra.run.dir``, default
``multirun/search/<space>``); each trial trains with ``python -m ergn_rl.train`` into
``SWEEP/trials/<n>`` and is scored on validation episodes. Run again, it runs only the trials
still missing and resumes the ones a stopped search left unfinished. Everything is in
:mod:`ergn_rl.training.search`; fields in ``conf/search.yaml``.

Before Hydra writes anything, the command is checked (search fields, space, distributions,
the trials' training config at every end of every range) and the sweep folder claimed, so a
bad value or a folder in use is one line and nothing is trained.
"""

from __future__ import annotations

import contextlib
import sys

import hydra
import yaml
from hydra.core.hydra_config import HydraConfig
from omegaconf import DictConfig

from ergn_rl.config import ConfigError
from ergn_rl.config.cli import (
    check_group_options,
    compose_command,
    hydra_errors_in_one_line,
    run_entry_point,
    single_run,
    user_errors_in_one_line,
)
from ergn_rl.config.compose import conf_dir
from ergn_rl.training.run_dir import exclusive_run_dir
from ergn_rl.training.search import (
    TrialFailed,
    TrialInterrupted,
    check_same_search,
    open_study,
    plan_search,
    restore_copy,
    run_search,
)
from ergn_rl.training.search_report import write_report
from ergn_rl.training.search_space import quote


@hydra.main(config_path=str(conf_dir()), config_name="search", version_base="1.3")
@user_errors_in_one_line
def main(cfg: DictConfig) -> float:
    plan = plan_search(cfg, HydraConfig.get().run.dir)
    restore_copy(plan)
    if plan.report_only:
        study = open_study(plan.sweep_dir, plan.sampler_seed, create=False)
        for name, path in write_report(study, plan.sweep_dir).items():
            print(f"{name}: {path}")
        return float("nan")
    try:
        best = run_search(plan)
    except TrialInterrupted as err:
        print(f"stopped: {err}", file=sys.stderr)
        raise SystemExit(130) from None
    except TrialFailed as err:
        print(f"error: {err}", file=sys.stderr)
        raise SystemExit(1) from None
    print(f"best validation score {best:.1f}: {plan.sweep_dir / 'best.yaml'}")
    return best


def search_keys() -> set[str]:
    """The top-level fields of ``conf/search.yaml`` (the search's own overrides)."""
    return set(yaml.safe_load((conf_dir() / "search.yaml").read_text())) - {"hydra"}


def translate_argv(argv: list[str]) -> list[str]:
    """The command line as Hydra should read it: ``params.F=DIST`` as a quoted string (Hydra
    would take ``choice(...)`` for a sweep of its own), ``~params.F`` as ``params.F=null``, and
    every override that is not the search's own collected into ``fixed=[...]``. Hydra's flags
    and their values (``--cfg job``) pass as they are."""
    own, out, fixed, at = search_keys() - {"params", "fixed"}, [], [], 0
    for arg in argv:
        key, sep, value = arg.partition("=")
        bare = key.lstrip("+~")
        head = bare.split(".")[0]
        if head == "params" and key.startswith("~"):
            out.append(f"++{bare}=null")
        elif arg.startswith("-") or not sep or head in (*own, "hydra") or bare == "params":
            out.append(arg)
        elif head == "fixed":
            raise ConfigError(f"invalid config: {arg}; allowed: give fixed train overrides "
                              "as they are (e.g. algo=dgn env.uavs=5)")
        elif head == "params":
            out.append(f"++{bare}={quote(value)}")
        else:
            at = at if fixed else len(out)  # (where the first one was: before any flag)
            fixed.append(arg)
    if fixed:
        out.insert(at, "fixed=[" + ",".join(quote(item) for item in fixed) + "]")
    return out


def claim_sweep_dir(argv: list[str]) -> contextlib.AbstractContextManager:
    """The whole command checked (:func:`~ergn_rl.training.search.plan_search`) and the sweep
    folder held for the search (released on exit); ``report_only`` holds nothing."""
    if any(a in ("-m", "--multirun") or a.startswith("hydra.mode") for a in argv):
        raise ConfigError("invalid command line: -m; allowed: one search per command (a "
                          "search runs its own trials)")
    if not single_run(argv):
        return contextlib.nullcontext()
    cfg = compose_command(argv, "search")
    check_group_options([str(o) for o in cfg.fixed])
    with hydra_errors_in_one_line():
        sweep_dir = str(cfg.hydra.run.dir)
    plan = plan_search(cfg, sweep_dir)
    restore_copy(plan)
    if plan.report_only:
        open_study(plan.sweep_dir, create=False)
        return contextlib.nullcontext()
    check_same_search(plan)
    held = contextlib.ExitStack()  # taken here, so that a folder in use is one line too
    held.enter_context(exclusive_run_dir(plan.sweep_dir, resume=True))
    return held


if __name__ == "__main__":
    sys.argv[1:] = user_errors_in_one_line(translate_argv)(sys.argv[1:])
    run_entry_point(main, prepare=claim_sweep_dir)

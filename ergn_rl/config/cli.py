"""Errors for people: the entry points turn a user error into one line on stderr.

A bad field value, an unknown group option (``algo=nope``) or a missing / broken checkpoint
prints ``error: <what, naming the field or the file, and the allowed values>`` and exits with
status 2, with no traceback. ``HYDRA_FULL_ERROR=1`` re-raises, for debugging.
"""

from __future__ import annotations

import contextlib
import functools
import os
import sys
from collections.abc import Callable

from omegaconf import DictConfig

from ergn_rl.config.compose import compose_config, conf_dir, group_options
from ergn_rl.config.schema import ConfigError

#: exceptions that mean "the user asked for something invalid", not "the program is broken"
USER_ERRORS = (ValueError, FileNotFoundError)


def fail(message: str) -> None:
    """Print one line to stderr and exit with status 2."""
    print(f"error: {message}", file=sys.stderr)
    raise SystemExit(2)


def debugging() -> bool:
    return os.environ.get("HYDRA_FULL_ERROR") == "1"


def check_group_options(argv: list[str]) -> None:
    """Refuse ``group=option`` arguments naming an option that does not exist, before Hydra
    composes (whose own message spans a dozen lines)."""
    root = conf_dir()
    for arg in argv:
        if "=" not in arg or arg.startswith(("-", "+", "~", "hydra")):
            continue
        group, value = arg.split("=", 1)
        if not (root / group).is_dir() or "." in group:
            continue
        for option in value.split(","):  # a multirun list: algo=dqn,dgn
            if option and not (root / group / f"{option}.yaml").is_file():
                fail(f"invalid config: {group}={option!r}; allowed: "
                     + " | ".join(group_options(group)))


def single_run(argv: list[str]) -> bool:
    """Whether the command is one plain run (no ``-m`` sweep, ``--cfg`` or other Hydra flag)."""
    return not any(a.startswith(("-", "hydra.mode")) for a in argv)


def compose_command(argv: list[str], config_name: str = "config") -> DictConfig:
    """The config (with its ``hydra`` node) that Hydra will run for a single run's ``argv``;
    an override Hydra cannot apply is a :class:`ConfigError` of one line."""
    with hydra_errors_in_one_line():
        return compose_config(argv, config_name, hydra=True)


@contextlib.contextmanager
def hydra_errors_in_one_line():
    """Hydra's and OmegaConf's errors in the block (a key that does not exist, an override it
    cannot merge or resolve) as a one-line :class:`ConfigError`."""
    from hydra.errors import HydraException
    from omegaconf.errors import OmegaConfBaseException

    try:
        yield
    except (HydraException, OmegaConfBaseException) as err:
        lines = [line.strip() for line in str(err).splitlines()
                 if line.strip() and not line.startswith("See https")]
        raise ConfigError("invalid command line: " + " ".join(lines)) from err


def user_errors_in_one_line(task: Callable) -> Callable:
    """Decorate a function (a Hydra task): a user error prints one line and exits non-zero."""

    @functools.wraps(task)
    def wrapper(*args, **kwargs):
        try:
            return task(*args, **kwargs)
        except USER_ERRORS as err:
            if debugging():
                raise
            fail(str(err).splitlines()[0] if str(err) else type(err).__name__)

    return wrapper


def run_entry_point(hydra_main: Callable, argv: list[str] | None = None,
                    prepare: Callable | None = None) -> None:
    """``python -m ergn_rl.<entry>``: check the group options, then run Hydra's main.

    ``prepare(argv)``, when given, runs before Hydra writes anything and returns a context
    manager held while Hydra's main runs (``ergn_rl.train`` validates and claims its run
    directory there); its user errors are one line too.
    """
    argv = sys.argv[1:] if argv is None else argv
    if not debugging():
        check_group_options(argv)
    held = user_errors_in_one_line(prepare)(argv) if prepare else contextlib.nullcontext()
    with held:
        hydra_main()

"""Errors for people: the entry points turn a user error into one line on stderr.

A bad field value, an unknown group option (``algo=nope``) or a missing / broken checkpoint
prints ``error: <what, naming the field or the file, and the allowed values>`` and exits with
status 2, with no traceback. ``HYDRA_FULL_ERROR=1`` re-raises, for debugging.
"""

from __future__ import annotations

import functools
import os
import sys
from collections.abc import Callable

from ergn_rl.config.compose import conf_dir, group_options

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


def user_errors_in_one_line(task: Callable) -> Callable:
    """Decorate a Hydra task function: a user error prints one line and exits non-zero."""

    @functools.wraps(task)
    def wrapper(*args, **kwargs):
        try:
            return task(*args, **kwargs)
        except USER_ERRORS as err:
            if debugging():
                raise
            fail(str(err).splitlines()[0] if str(err) else type(err).__name__)

    return wrapper


def run_entry_point(hydra_main: Callable, argv: list[str] | None = None) -> None:
    """``python -m ergn_rl.<entry>``: check the group options, then run Hydra's main."""
    if not debugging():
        check_group_options(sys.argv[1:] if argv is None else argv)
    hydra_main()

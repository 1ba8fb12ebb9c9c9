"""Search distributions written as Hydra's Optuna sweeper writes them, read by Hydra's own
override parser into Optuna distributions.

| written                        | Optuna distribution                                     |
|--------------------------------|---------------------------------------------------------|
| ``choice(a, b, c)`` or ``a,b,c`` | ``CategoricalDistribution([a, b, c])``                  |
| ``range(lo, hi[, step])``        | ``IntDistribution(lo, hi, step)`` (``FloatDistribution`` |
|                                | with a float end or step); ``hi`` can be drawn          |
| ``interval(lo, hi)``             | ``FloatDistribution(lo, hi)``; on an integer field,     |
|                                | ``IntDistribution(lo, hi)``                             |
| ``tag(log, interval(lo, hi))``   | the same with ``log=True``; ``tag(log, range(lo, hi))`` too |

Hydra 1.3's ``interval`` turns its ends into floats, so the sweeper could not draw integers
from an interval; here an integer field (e.g. ``td.hard_update_interval``) gets integers.
"""

from __future__ import annotations

import re

from ergn_rl.config import ConfigError

FORMS = ("choice(a, b, ...) | range(lo, hi[, step]) | interval(lo, hi) | "
         "tag(log, interval(lo, hi))")
_PLAIN = re.compile(r"[A-Za-z_][\w\-/.]*")


def flatten(node, prefix: str = "") -> dict:
    """``{"td": {"gamma": x}}`` (or ``{"td.gamma": x}``) -> ``{"td.gamma": x}``."""
    if not isinstance(node, dict):
        return {prefix: node}
    out = {}
    for key, value in node.items():
        out.update(flatten(value, f"{prefix}.{key}" if prefix else str(key)))
    return out


def parse_distribution(field: str, text, integer: bool = False):
    """The Optuna distribution of ``params.FIELD=TEXT``; ``integer``: the field holds an
    integer. Anything else is one line naming the field and the allowed forms."""
    from hydra.core.override_parser.overrides_parser import OverridesParser

    def bad(why: str = "") -> ConfigError:
        return ConfigError(f"invalid config: params.{field}={text!r}{why}; allowed: {FORMS}")

    try:
        override = OverridesParser.create().parse_override(f"{field}={text}")
    except Exception:  # noqa: BLE001 - Hydra's parse errors span lines and types
        raise bad() from None
    if not override.is_sweep_override():
        raise bad(" is one value, not a distribution (fix a field with a plain override)")
    try:
        return _distribution(override, integer)
    except (TypeError, ValueError) as err:
        raise bad(f" ({err})") from None


def _distribution(override, integer: bool):
    """An Override holding a sweep -> its Optuna distribution (TypeError / ValueError when
    the sweep has no counterpart)."""
    from hydra.core.override_parser.types import ChoiceSweep, IntervalSweep, RangeSweep
    from optuna.distributions import (
        CategoricalDistribution,
        FloatDistribution,
        IntDistribution,
    )

    sweep = override.value()
    log = "log" in sweep.tags
    if sweep.tags - {"log"} or (log and isinstance(sweep, ChoiceSweep)):
        raise ValueError("the one tag is log, on interval or range")
    if isinstance(sweep, ChoiceSweep):
        return CategoricalDistribution([_choice(x) for x in sweep.list])
    if isinstance(sweep, RangeSweep):
        lo, hi, step = sweep.start, sweep.stop, sweep.step
        if log and step != 1:
            raise ValueError("a log range has step 1")
        if all(isinstance(x, int) for x in (lo, hi, step)):
            return IntDistribution(lo, hi, log=log, step=step)
        return FloatDistribution(float(lo), float(hi), log=log,
                                 step=None if log else float(step))
    if isinstance(sweep, IntervalSweep):
        if integer:
            lo, hi = int(sweep.start), int(sweep.end)
            if (lo, hi) != (sweep.start, sweep.end):
                raise ValueError("an integer field needs integer ends")
            return IntDistribution(lo, hi, log=log)
        return FloatDistribution(float(sweep.start), float(sweep.end), log=log)
    raise TypeError(f"{type(sweep).__name__} is not a search distribution")


def _choice(x):
    """One choice as a plain value (Optuna's categorical choices are None, bool, int, float
    or str)."""
    from hydra.core.override_parser.types import QuotedString

    if isinstance(x, QuotedString):
        return x.text
    if x is None or isinstance(x, (bool, int, float, str)):
        return x
    raise TypeError(f"choice {x!r} is not a number, string, bool or null")


def corner_values(dist) -> list:
    """The values a distribution can reach at its ends (every choice of a categorical)."""
    from optuna.distributions import CategoricalDistribution

    if isinstance(dist, CategoricalDistribution):
        return list(dist.choices)
    return [dist.low, dist.high]


def as_override(field: str, value) -> str:
    """``field=value`` as a train override (strings quoted when Hydra needs it)."""
    if value is None:
        text = "null"
    elif isinstance(value, bool):
        text = str(value).lower()
    elif isinstance(value, str):
        text = value if _PLAIN.fullmatch(value) else quote(value)
    else:
        text = repr(value)
    return f"{field}={text}"


def quote(text: str) -> str:
    """``text`` as one quoted Hydra override value."""
    if "'" not in text:
        return f"'{text}'"
    if '"' not in text:
        return f'"{text}"'
    return "'" + text.replace("'", "\\'") + "'"

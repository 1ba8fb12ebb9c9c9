"""Mean, standard deviation and Student-t 95% confidence intervals (no SciPy needed)."""

from __future__ import annotations

import math
from collections.abc import Sequence

# two-sided 95% Student-t critical values t_{0.975, df}
_T975 = {1: 12.706, 2: 4.303, 3: 3.182, 4: 2.776, 5: 2.571, 6: 2.447, 7: 2.365, 8: 2.306,
         9: 2.262, 10: 2.228, 11: 2.201, 12: 2.179, 13: 2.160, 14: 2.145, 15: 2.131,
         16: 2.120, 17: 2.110, 18: 2.101, 19: 2.093, 20: 2.086, 25: 2.060, 30: 2.042,
         40: 2.021, 60: 2.000, 120: 1.980}


def t_critical(df: int) -> float:
    """t_{0.975, df}, linear in 1/df between tabulated points (exact at the table's entries)."""
    if df < 1:
        return float("nan")
    if df in _T975:
        return _T975[df]
    keys = sorted(_T975)
    if df > keys[-1]:
        lo, hi, t_lo, t_hi = keys[-1], math.inf, _T975[keys[-1]], 1.960
    else:
        lo = max(k for k in keys if k < df)
        hi = min(k for k in keys if k > df)
        t_lo, t_hi = _T975[lo], _T975[hi]
    w = (1 / lo - 1 / df) / (1 / lo - (0 if hi == math.inf else 1 / hi))
    return t_lo + w * (t_hi - t_lo)


def mean_ci(values: Sequence[float]) -> dict:
    """``{"mean", "std", "ci95", "n"}``: sample std (ddof=1) and the t-interval half-width."""
    xs = [float(v) for v in values]
    n = len(xs)
    if n == 0:
        return {"mean": float("nan"), "std": float("nan"), "ci95": float("nan"), "n": 0}
    mean = sum(xs) / n
    if n == 1:
        return {"mean": mean, "std": 0.0, "ci95": float("nan"), "n": 1}
    std = math.sqrt(sum((x - mean) ** 2 for x in xs) / (n - 1))
    return {"mean": mean, "std": std, "ci95": t_critical(n - 1) * std / math.sqrt(n), "n": n}


def diff_ci(a: Sequence[float], b: Sequence[float]) -> dict:
    """Welch's comparison of two samples: ``{"diff": mean(a) - mean(b), "ci95", "df"}``.

    The half-width is ``t_{0.975, df} * sqrt(var_a/n_a + var_b/n_b)`` with the
    Welch-Satterthwaite ``df``, rounded down (a slightly wider, conservative interval). Needs at
    least two values on each side; else ``ci95`` is NaN.
    """
    sa, sb = mean_ci(a), mean_ci(b)
    diff = sa["mean"] - sb["mean"]
    if sa["n"] < 2 or sb["n"] < 2:
        return {"diff": diff, "ci95": float("nan"), "df": float("nan")}
    va, vb = sa["std"] ** 2 / sa["n"], sb["std"] ** 2 / sb["n"]
    denom = va**2 / (sa["n"] - 1) + vb**2 / (sb["n"] - 1)
    if denom == 0:  # no spread (or one too small to square): the pooled degrees of freedom
        df = float(sa["n"] + sb["n"] - 2)
    else:
        df = (va + vb) ** 2 / denom
    return {"diff": diff, "ci95": t_critical(max(1, math.floor(df))) * math.sqrt(va + vb),
            "df": df}

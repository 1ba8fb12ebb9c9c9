"""Aggregate statistics over seeds, with rliable (Agarwal et al. 2021, "Deep Reinforcement
Learning at the Edge of the Statistical Precipice"): the interquartile mean (IQM) and the mean
with stratified-bootstrap 95 % intervals, and the probability of improvement between methods.

| input            | shape           | meaning                                                |
|------------------|-----------------|--------------------------------------------------------|
| ``scores[name]`` | [runs, tasks]   | one score per training run (seed) and task (scenario)  |

Scores are normalised by the caller (cells / L*L here, so 1.0 is the whole map). With one task
the IQM trims the lowest and highest quarter of the runs (``floor(runs / 4)`` on each side).

Example:
    >>> import numpy as np
    >>> scores = {"a": np.array([[0.80], [0.82], [0.84], [0.86], [0.88]]),
    ...           "b": np.array([[0.70], [0.72], [0.74], [0.76], [0.78]])}
    >>> est = interval_estimates(scores, reps=200)
    >>> round(est["a"]["iqm"], 2), round(est["b"]["iqm"], 2)
    (0.84, 0.74)
    >>> [round(p["p"], 2) for p in improvement(scores, [("a", "b")], reps=200)]
    [1.0]
"""

from __future__ import annotations

import warnings
from itertools import permutations

import numpy as np

#: bootstrap replications (rliable's own examples use 2,000 for the probability of improvement)
REPS = 2_000


def _rliable():
    """rliable's bootstrap module, imported on first use (it pulls in SciPy, pandas, arch)."""
    from rliable import library

    return library


def _estimates(library, data: dict, func, reps: int, seed: int):
    """rliable's ``get_interval_estimates``, reproducible: rliable 1.2 draws its resampled
    runs from NumPy's global generator (``np.random.choice``), so that is seeded here and put
    back afterwards (arch also warns that a ``RandomState`` is deprecated: silenced)."""
    saved = np.random.get_state()
    np.random.seed(seed)
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", FutureWarning)
            return library.get_interval_estimates(data, func, reps=reps,
                                                  random_state=np.random.RandomState(seed))
    finally:
        np.random.set_state(saved)


def iqm_and_mean(scores: np.ndarray) -> np.ndarray:
    """``[IQM, mean]`` of a ``[runs, tasks]`` matrix: rliable's ``aggregate_iqm`` (SciPy's
    ``trim_mean(x, 0.25)`` of all scores) and ``aggregate_mean`` (the mean of task means),
    vectorised for the bootstrap (tests hold it equal to rliable's)."""
    flat = np.sort(scores, axis=None)
    cut = int(0.25 * flat.size)
    return np.array([flat[cut: flat.size - cut].mean(), scores.mean(axis=0).mean()])


def prob_improvement(x: np.ndarray, y: np.ndarray) -> float:
    """``P(X > Y)``: rliable's ``probability_of_improvement`` (the Mann-Whitney U of each task
    over ``runs_x * runs_y``, ties counting half, averaged over tasks), without SciPy's exact
    p-value that makes rliable's about ten times slower (tests hold the two equal)."""
    gt = (x[:, None, :] > y[None, :, :]).mean(axis=(0, 1))
    eq = (x[:, None, :] == y[None, :, :]).mean(axis=(0, 1))
    return float((gt + 0.5 * eq).mean())


def interval_estimates(scores: dict[str, np.ndarray], reps: int = REPS, seed: int = 0,
                       ) -> dict[str, dict[str, float]]:
    """Per method ``{"runs", "iqm", "iqm_lo", "iqm_hi", "mean", "mean_lo", "mean_hi"}``: the
    point estimates and their stratified-bootstrap 95 % percentile intervals (rliable)."""
    points, intervals = _estimates(
        _rliable(), {k: np.asarray(v, dtype=float) for k, v in scores.items()}, iqm_and_mean,
        reps, seed)
    out = {}
    for name, (iqm, mean) in points.items():
        (iqm_lo, mean_lo), (iqm_hi, mean_hi) = intervals[name]
        out[name] = {"runs": int(np.asarray(scores[name]).shape[0]), "iqm": float(iqm),
                     "iqm_lo": float(iqm_lo), "iqm_hi": float(iqm_hi), "mean": float(mean),
                     "mean_lo": float(mean_lo), "mean_hi": float(mean_hi)}
    return out


def improvement(scores: dict[str, np.ndarray], pairs: list[tuple[str, str]] | None = None,
                reps: int = REPS, seed: int = 0) -> list[dict]:
    """``P(X > Y)`` for each ``(X, Y)`` pair (default: every ordered pair), with its
    stratified independent-bootstrap 95 % interval: one dict ``{"x", "y", "p", "lo", "hi"}`` per
    pair. ``P(X > Y)`` is the Mann-Whitney statistic over the runs of X and Y (ties count
    half), averaged over tasks; an interval that excludes 0.5 is a ranking that holds."""
    pairs = pairs if pairs is not None else list(permutations(scores, 2))
    data = {f"{x},{y}": (np.asarray(scores[x], dtype=float), np.asarray(scores[y], dtype=float))
            for x, y in pairs}
    points, intervals = _estimates(_rliable(), data, prob_improvement, reps, seed)
    out = []
    for x, y in pairs:
        lo, hi = np.ravel(intervals[f"{x},{y}"])
        out.append({"x": x, "y": y, "p": float(points[f"{x},{y}"]), "lo": float(lo),
                    "hi": float(hi)})
    return out


def holds(pair: dict) -> bool:
    """Whether a probability-of-improvement interval excludes 0.5 (either side)."""
    return pair["lo"] > 0.5 or pair["hi"] < 0.5


def episode_set_sd(values: np.ndarray, set_size: int = 100) -> float:
    """The spread due to which episodes were drawn: the standard deviation (ddof=1) of the
    means of consecutive, disjoint sets of ``set_size`` episodes of one evaluation (NaN with
    fewer than two whole sets). Episodes of one evaluation seed are independent draws."""
    sets = len(values) // set_size
    if sets < 2:
        return float("nan")
    means = np.asarray(values[: sets * set_size], dtype=float).reshape(sets, set_size).mean(1)
    return float(means.std(ddof=1))

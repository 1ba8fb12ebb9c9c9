"""A ranking of methods that holds: IQM and mean over seeds with stratified-bootstrap 95 %
intervals, the probability of improvement between every pair, and the two spreads beside them
(which seed was trained, which test episodes were drawn). Statistics from
:mod:`ergn_rl.evaluation.aggregate` (rliable).

A *method* is a report label (``"ergn_lstm [guide_margin]"``) with its runs, each

| key          | meaning                                                             |
|--------------|---------------------------------------------------------------------|
| ``score``    | the run's mean over its test episodes (e.g. cells at the last step) |
| ``episodes`` | the per-episode values behind it, or None (older kept runs)         |
| ``n_episodes`` | optional: how many test episodes (default: ``len(episodes)``)     |

Example:
    >>> runs = {m: [{"score": s, "episodes": None} for s in v]
    ...         for m, v in {"a": [800, 810, 820], "b": [700, 720, 740]}.items()}
    >>> rows, pairs = rank_methods(runs, cells=900, reps=200)
    >>> [r["method"] for r in rows], round(pairs[0]["p"], 2)
    (['a', 'b'], 1.0)
"""

from __future__ import annotations

import numpy as np

from ergn_rl.evaluation.aggregate import (
    REPS,
    episode_set_sd,
    holds,
    improvement,
    interval_estimates,
)


def rank_methods(runs: dict[str, list[dict]], cells: int, reps: int = REPS, seed: int = 0,
                 set_size: int = 100) -> tuple[list[dict], list[dict]]:
    """``(rows, pairs)``: one row per method with two or more runs, best IQM first (values in
    the score's own unit: the bootstrap runs on ``score / cells``), and ``P(X > Y)`` for every
    pair with X ranked above Y."""
    runs = {k: v for k, v in runs.items() if len(v) >= 2}
    scores = {k: np.array([[r["score"] / cells] for r in v]) for k, v in runs.items()}
    est = interval_estimates(scores, reps=reps, seed=seed)
    rows = []
    for name, e in est.items():
        values = [r["score"] for r in runs[name]]
        sets = [episode_set_sd(np.asarray(r["episodes"]), set_size) for r in runs[name]
                if r["episodes"] is not None]
        rows.append({"method": name, "runs": e["runs"],
                     **{k: v * cells for k, v in e.items() if k != "runs"},
                     "seed_sd": float(np.std(values, ddof=1)),
                     "episode_set_sd": float(np.nanmean(sets)) if sets else float("nan"),
                     "episodes": _episode_counts(runs[name])})
    rows.sort(key=lambda r: -r["iqm"])
    order = [r["method"] for r in rows]
    pairs = [(order[i], order[j]) for i in range(len(order)) for j in range(i + 1, len(order))]
    return rows, improvement(scores, pairs, reps=reps, seed=seed) if pairs else []


def _episode_counts(runs: list[dict]) -> int | str:
    """The runs' number of test episodes: ``500``, or ``"100-500"`` where they differ."""
    counts = [_n_episodes(r) for r in runs]
    lo, hi = min(counts), max(counts)
    return lo if lo == hi else f"{lo}-{hi}"


def _n_episodes(run: dict) -> int:
    if run.get("n_episodes"):
        return int(run["n_episodes"])
    return len(run["episodes"]) if run["episodes"] is not None else 0


def _ci(row: dict, key: str) -> str:
    return f"{row[key]:.1f} [{row[f'{key}_lo']:.1f}, {row[f'{key}_hi']:.1f}]"


def _num(v: float) -> str:
    return "-" if v != v else f"{v:.1f}"


def ranking_table(rows: list[dict], unit: str = "cells") -> str:
    """Markdown: rank, method, runs, IQM and mean with their 95 % intervals, the seed spread
    and the episode-sampling spread."""
    lines = [f"| rank | method | runs | IQM {unit} [95% CI] | mean {unit} [95% CI] | seed sd | "
             "episode-set sd | test episodes / run |", "|---|---|---|---|---|---|---|---|"]
    for i, r in enumerate(rows, 1):
        lines.append(f"| {i} | {r['method']} | {r['runs']} | {_ci(r, 'iqm')} | "
                     f"{_ci(r, 'mean')} | {_num(r['seed_sd'])} | {_num(r['episode_set_sd'])} "
                     f"| {r['episodes'] or '-'} |")
    return "\n".join(lines)


def improvement_table(pairs: list[dict]) -> str:
    """Markdown: ``P(X > Y)`` with its 95 % interval for each pair (bold: excludes 0.5)."""
    lines = ["| X | Y | P(X > Y) [95% CI] | holds |", "|---|---|---|---|"]
    for p in pairs:
        text = f"{p['p']:.2f} [{p['lo']:.2f}, {p['hi']:.2f}]"
        ok = holds(p)
        lines.append(f"| {p['x']} | {p['y']} | {f'**{text}**' if ok else text} | "
                     f"{'yes' if ok else 'no'} |")
    return "\n".join(lines)

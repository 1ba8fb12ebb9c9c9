"""Matplotlib figures in the paper's style (Agg backend: no display needed)."""

from __future__ import annotations

import csv
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
from cycler import cycler  # noqa: E402

#: line plots: ten colours solid, then the same ten dashed (20 lines stay apart)
LINES = cycler(linestyle=["-", "--"]) * cycler(color=plt.cm.tab10.colors)
#: more legend entries than this go outside the axes, to the right
LEGEND_INSIDE = 6


def read_csv(path: str | Path) -> dict[str, list[float]]:
    """Columns of a CSV as float lists (empty cells become NaN)."""
    with open(path, newline="") as fh:
        rows = list(csv.DictReader(fh))
    cols = rows[0].keys() if rows else []
    return {c: [float(r[c]) if r[c] not in ("", None) else float("nan") for r in rows]
            for c in cols}


def plot_coverage_curves(curves: dict[str, str | Path], out: str | Path, cells: int | None = None,
                         title: str = "Explored cells per time step",
                         ylabel: str = "explored cells") -> Path:
    """Figure 10: mean explored cells (or another per-step CSV curve, ``ylabel``) against the
    time step, with the 95% CI as a band."""
    fig, ax = plt.subplots(figsize=(6.4, 4.0), dpi=110)
    ax.set_prop_cycle(LINES)
    for label, path in curves.items():
        c = read_csv(path)
        lo = [m - h for m, h in zip(c["mean"], c["ci95"])]
        hi = [m + h for m, h in zip(c["mean"], c["ci95"])]
        ax.plot(c["step"], c["mean"], label=label)
        ax.fill_between(c["step"], lo, hi, alpha=0.2)
    if cells:
        ax.axhline(cells, color="grey", lw=0.8, ls="--")
    return _finish(fig, ax, out, "time step", ylabel, title)


def plot_training_curves(runs: dict[str, list[dict[str, list[float]]]], column: str,
                         out: str | Path, ylabel: str, title: str) -> Path:
    """Figures 8-9: ``column`` of metrics.csv against frames, mean over seeds with a min-max
    band, one line per variant. ``runs`` maps a variant to its seeds' metrics columns."""
    fig, ax = plt.subplots(figsize=(6.4, 4.0), dpi=110)
    ax.set_prop_cycle(LINES)
    for label, seeds in runs.items():
        series = [_episode_rows(m, column) for m in seeds]
        series = [s for s in series if s[0]]
        if not series:
            continue
        n = min(len(s[0]) for s in series)
        frames = series[0][0][:n]
        vals = [[s[1][i] for s in series] for i in range(n)]
        mean = [sum(v) / len(v) for v in vals]
        ax.plot(frames, _smooth(mean), label=f"{label} (n={len(series)})")
        ax.fill_between(frames, _smooth([min(v) for v in vals]), _smooth([max(v) for v in vals]),
                        alpha=0.15)
    return _finish(fig, ax, out, "training frames (world-steps)", ylabel, title)


def plot_bars(values: dict[str, tuple[float, float]], out: str | Path, ylabel: str,
              title: str) -> Path:
    """Figure 12 style: one bar per variant (mean) with its 95% CI as the error bar."""
    fig, ax = plt.subplots(figsize=(6.4, 4.0), dpi=110)
    labels = list(values)
    ax.bar(labels, [values[k][0] for k in labels],
           yerr=[0 if values[k][1] != values[k][1] else values[k][1] for k in labels],
           capsize=4, color="tab:blue", alpha=0.8)
    ax.tick_params(axis="x", labelrotation=20)
    return _finish(fig, ax, out, "", ylabel, title, legend=False)


def plot_differences(rows: list[dict], panels: tuple[tuple[str, str], ...], out: str | Path,
                     title: str) -> Path:
    """A forest plot of a comparison table (:func:`ergn_rl.evaluation.compare.compare_groups`):
    per panel ``(key, label)`` one horizontal bar per non-reference row, its difference from the
    reference with the 95% interval, and a line at zero."""
    rows = [r for r in rows if not r["is_reference"]][::-1]
    fig, axes = plt.subplots(1, len(panels), figsize=(4.2 * len(panels), 0.45 * len(rows) + 1.6),
                             dpi=110, sharey=True, squeeze=False)
    names = [f"{r['algo']} [{r['recipe']}]" for r in rows]
    for ax, (key, label) in zip(axes[0], panels):
        diffs = [r[f"{key}_diff"] for r in rows]
        cis = [0 if r[f"{key}_diff_ci95"] != r[f"{key}_diff_ci95"] else r[f"{key}_diff_ci95"]
               for r in rows]
        ax.barh(names, diffs, xerr=cis, capsize=3, alpha=0.8,
                color=["tab:red" if d < 0 else "tab:green" for d in diffs])
        ax.axvline(0, color="black", lw=0.8)
        ax.set_xlabel(f"Δ {label} (95% CI)")
        ax.grid(alpha=0.3, axis="x")
    fig.suptitle(title)
    fig.tight_layout()
    fig.savefig(out)
    plt.close(fig)
    return Path(out)


def _finish(fig, ax, out, xlabel: str, ylabel: str, title: str, legend: bool = True) -> Path:
    """Label, grid, legend, save and close a figure."""
    ax.set_xlabel(xlabel)
    ax.set_ylabel(ylabel)
    ax.set_title(title)
    ax.grid(alpha=0.3)
    if legend and len(ax.get_legend_handles_labels()[1]) > LEGEND_INSIDE:
        fig.set_size_inches(fig.get_figwidth() + 3.2, fig.get_figheight())
        ax.legend(loc="upper left", bbox_to_anchor=(1.01, 1.0), fontsize="small")
    elif legend:
        ax.legend()
    fig.tight_layout()
    fig.savefig(out)
    plt.close(fig)
    return Path(out)


def _episode_rows(metrics: dict[str, list[float]], column: str):
    """(frames, values) for the rows of metrics.csv in which an episode ended."""
    pairs = [(f, v) for f, v in zip(metrics.get("frames", []), metrics.get(column, []))
             if v == v]
    return [p[0] for p in pairs], [p[1] for p in pairs]


def _smooth(xs: list[float], k: int = 5) -> list[float]:
    out = []
    for i in range(len(xs)):
        window = xs[max(0, i - k + 1): i + 1]
        out.append(sum(window) / len(window))
    return out


def plot_ranking(rows: list[dict], pairs: list[dict], out: str | Path,
                 references: dict[str, float] | None = None, unit: str = "cells") -> Path:
    """The ranking figure (:func:`ergn_rl.evaluation.ranking.rank_methods`), drawn by rliable's
    own plotters: IQM and mean with their 95 % intervals, best first (``references``: scripted
    policies' values as dashed lines), and beside it ``P(X > Y)`` for each adjacent pair of the
    ranking."""
    import numpy as np
    from rliable import plot_utils

    names = [r["method"] for r in rows][::-1]  # rliable draws the first name at the bottom
    by = {r["method"]: r for r in rows}
    points = {n: np.array([by[n]["iqm"], by[n]["mean"]]) for n in names}
    intervals = {n: np.array([[by[n]["iqm_lo"], by[n]["mean_lo"]],
                              [by[n]["iqm_hi"], by[n]["mean_hi"]]]) for n in names}
    fig, axes = plot_utils.plot_interval_estimates(
        points, intervals, ["IQM", "Mean"], algorithms=names, xlabel=unit,
        subfigure_width=4.2, row_height=0.45, xlabel_y_coordinate=-0.25 / max(len(names), 1)**0.5)
    for ax in np.atleast_1d(axes):
        for label, value in (references or {}).items():
            ax.axvline(value, color="grey", ls="--", lw=0.8)
            ax.text(value, len(names) - 0.4, label, rotation=90, fontsize=7, color="grey",
                    va="top", ha="right")
    fig.savefig(out, bbox_inches="tight", dpi=110)
    plt.close(fig)
    adjacent = [p for p in pairs if [r["method"] for r in rows].index(p["y"])
                == [r["method"] for r in rows].index(p["x"]) + 1]
    if adjacent:
        sep = "|"  # not rliable's ",": a label may hold one ("dgn [guide_margin, eps 0.02]")
        probs = {f"{p['x']}{sep}{p['y']}": np.array([p["p"]]) for p in adjacent}
        cis = {f"{p['x']}{sep}{p['y']}": np.array([[p["lo"]], [p["hi"]]]) for p in adjacent}
        ax = plot_utils.plot_probability_of_improvement(
            probs, cis, pair_separator=sep, figsize=(4.8, 0.5 * len(adjacent) + 1.2),
            ticklabelsize="small", labelsize="small")
        ax.figure.savefig(Path(out).with_name(Path(out).stem + "_improvement.png"),
                          bbox_inches="tight", dpi=110)
        plt.close(ax.figure)
    return Path(out)


def plot_heatmaps(rows: list[dict], out: str | Path, key: str = "coverage_final",
                  title: str = "Explored cells at step 200 under faults") -> Path:
    """The robustness heatmaps (:func:`ergn_rl.evaluation.robustness.aggregate` rows): one
    panel per ``loss_prob``, a row per method, a column per ``(link_drop, fault_rate)``, the
    colour and the number the mean of ``key``."""
    import numpy as np

    methods = list(dict.fromkeys(r["method"] for r in rows))
    losses = sorted({r["loss_prob"] for r in rows})
    cols = sorted({(r["link_drop"], r["fault_rate"]) for r in rows})
    by = {(r["method"], r["loss_prob"], r["link_drop"], r["fault_rate"]): r[f"{key}_mean"]
          for r in rows}
    grids = [np.array([[by.get((m, q, link, f), np.nan) for link, f in cols] for m in methods])
             for q in losses]
    finite = np.concatenate([g[np.isfinite(g)] for g in grids]) if grids else np.array([])
    lo, hi = (finite.min(), finite.max()) if finite.size else (0.0, 1.0)
    fig, axes = plt.subplots(1, len(losses), figsize=(0.55 * len(cols) * len(losses) + 3.0,
                                                      0.42 * len(methods) + 2.2),
                             dpi=110, squeeze=False, sharey=True)
    for ax, q, g in zip(axes[0], losses, grids):
        image = ax.imshow(g, vmin=lo, vmax=hi, cmap="viridis", aspect="auto")
        for (i, j), v in np.ndenumerate(g):
            if v == v:
                ax.text(j, i, f"{v:.0f}", ha="center", va="center", fontsize=6,
                        color="white" if v < (lo + hi) / 2 else "black")
        ax.set_xticks(range(len(cols)), [f"l{link:g}\nf{f:g}" for link, f in cols], fontsize=6)
        ax.set_yticks(range(len(methods)), methods, fontsize=7)
        ax.set_title(f"loss_prob {q:g}", fontsize=9)
        ax.set_xlabel("link_drop (l), fault_rate (f)", fontsize=7)
    fig.colorbar(image, ax=axes[0].tolist(), shrink=0.8, label=title.split(" under")[0])
    fig.suptitle(title, y=1.04)
    fig.savefig(out, bbox_inches="tight")
    plt.close(fig)
    return Path(out)


def plot_fault_lines(rows: list[dict], out: str | Path, key: str = "coverage_final",
                     params: tuple[str, ...] = ("fault_rate", "link_drop", "loss_prob"),
                     ylabel: str = "explored cells at step 200") -> Path:
    """One panel per fault parameter: ``key`` (mean, 95 % CI as error bars) against its value,
    the other parameters at 0, one line per method."""
    fig, axes = plt.subplots(1, len(params), figsize=(4.2 * len(params), 3.8), dpi=110,
                             sharey=True, squeeze=False)
    methods = list(dict.fromkeys(r["method"] for r in rows))
    for ax, param in zip(axes[0], params):
        for m in methods:
            line = sorted((r[param], r[f"{key}_mean"], r[f"{key}_ci95"]) for r in rows
                          if r["method"] == m and all(r[p] == 0 for p in params if p != param))
            if line:
                ax.errorbar([x for x, _, _ in line], [y for _, y, _ in line],
                            yerr=[0 if c != c else c for _, _, c in line], marker="o",
                            capsize=3, label=m)
        ax.set_xlabel(f"{param} (the others 0)")
        ax.grid(alpha=0.3)
    axes[0][0].set_ylabel(ylabel)
    axes[0][-1].legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(out)
    plt.close(fig)
    return Path(out)

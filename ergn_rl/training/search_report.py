"""The record of a search, written into its folder at the end of every run of it (and by
``python -m ergn_rl.search report_only=true``):

| file             | what                                                                   |
|------------------|------------------------------------------------------------------------|
| ``trials.csv``     | one row per trial: number, directory, state, value, seed, train and    |
|                  | wall seconds, the trial it retries, then each parameter                 |
| ``best.yaml``      | the best completed trial: its value, its choices as train overrides    |
| ``importance.csv`` | Optuna's parameter importance (its default evaluator, PED-ANOVA)       |
| ``slice.png``      | the score against each choice (``optuna.visualization.matplotlib``)     |
| ``importance.png`` | the importance as a bar chart                                          |
"""

from __future__ import annotations

import csv
import logging
import warnings
from pathlib import Path

import yaml

from ergn_rl.training.search_space import as_override

log = logging.getLogger("ergn_rl")

ATTRS = ("dir", "seed", "train_seconds", "wall_seconds", "retry_of")


def write_report(study, sweep_dir: str | Path) -> dict:
    """Every file of the module's table that the study has enough trials for; returns
    ``{name: path}`` of those written."""
    out_dir = Path(sweep_dir)
    written = {"trials.csv": write_trials_csv(study, out_dir / "trials.csv")}
    best = write_best_yaml(study, out_dir / "best.yaml")
    if best:
        written["best.yaml"] = best
    importance = write_importance(study, out_dir / "importance.csv")
    if importance:
        written["importance.csv"] = importance
    written.update(write_plots(study, out_dir))
    return written


def trial_rows(study) -> list[dict]:
    """One dict per trial (the columns of ``trials.csv``)."""
    names = sorted({k for t in study.trials for k in t.distributions})
    rows = []
    for t in study.trials:
        row = {"number": t.number, "state": t.state.name,
               "value": "" if t.value is None else round(t.value, 3)}
        row.update({k: t.user_attrs.get(k, "") for k in ATTRS})
        row.update({k: t.params.get(k, "") for k in names})
        rows.append(row)
    return rows


def write_trials_csv(study, path: Path) -> Path:
    rows = trial_rows(study)
    columns = list(rows[0]) if rows else ["number", "state", "value", *ATTRS]
    with open(path, "w", newline="") as fh:
        writer = csv.DictWriter(fh, fieldnames=columns)
        writer.writeheader()
        writer.writerows(rows)
    return path


def write_best_yaml(study, path: Path) -> Path | None:
    """The best completed trial as train overrides (None while no trial completed)."""
    try:
        best = study.best_trial
    except ValueError:
        return None
    attrs = best.user_attrs
    data = {"trial": best.number, "dir": f"trials/{attrs.get('dir', best.number)}",
            "value": round(best.value, 3),
            "objective": f"mean cells at the last step of checkpoints/final.pt over "
                         f"{attrs.get('val_episodes')} validation episodes (seed "
                         f"{attrs.get('val_seed')})",
            "overrides": [as_override(k, v) for k, v in best.params.items()],
            "params": dict(best.params)}
    path.write_text("# the best trial of this search (written by ergn_rl.search)\n"
                    + yaml.safe_dump(data, sort_keys=False))
    return path


def importances(study) -> dict:
    """Optuna's parameter importances ({} while the study has too few completed trials)."""
    import optuna

    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            return optuna.importance.get_param_importances(study)
    except (ValueError, RuntimeError, ZeroDivisionError) as err:
        log.info("no parameter importance yet: %s", err)
        return {}


def write_importance(study, path: Path) -> Path | None:
    values = importances(study)
    if not values:
        return None
    with open(path, "w", newline="") as fh:
        writer = csv.writer(fh)
        writer.writerow(["param", "importance"])
        writer.writerows([k, round(v, 4)] for k, v in values.items())
    return path


def write_plots(study, out_dir: Path) -> dict:
    """``slice.png`` and ``importance.png`` through ``optuna.visualization.matplotlib``
    (with at least two completed trials)."""
    import matplotlib

    matplotlib.use("Agg")
    logging.getLogger("matplotlib").setLevel(logging.WARNING)  # (its axis-unit notes)
    import matplotlib.pyplot as plt
    from optuna.trial import TrialState

    if len(study.get_trials(deepcopy=False, states=(TrialState.COMPLETE,))) < 2:
        return {}
    from optuna.visualization.matplotlib import plot_param_importances, plot_slice

    written = {}
    for name, plot in (("slice.png", plot_slice), ("importance.png", plot_param_importances)):
        try:
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")
                axes = plot(study)
        except (ValueError, RuntimeError, ZeroDivisionError, ImportError) as err:
            log.info("no %s: %s", name, err)
            continue
        first = axes.flat[0] if hasattr(axes, "flat") else axes
        first.figure.savefig(out_dir / name, dpi=110, bbox_inches="tight")
        plt.close(first.figure)
        written[name] = out_dir / name
    return written

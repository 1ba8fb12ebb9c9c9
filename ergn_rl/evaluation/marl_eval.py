"""Evaluations in marl-eval's JSON layout (Gorsane et al. 2022, "Towards a Standardised
Performance Evaluation Protocol for Cooperative MARL"), so that they merge with results from
BenchMARL and other tools that write it::

    {ENV: {TASK: {ALGORITHM: {"run_SEED": {
        "step_0": {"step_count": FRAMES, METRIC: [one value per test episode], ...},
        "absolute_metrics": {METRIC: [one value per test episode], ...}}}}}}

``step_0`` is the evaluated checkpoint, at the world-steps it was trained for, and
``absolute_metrics`` the same episodes: the package evaluates one checkpoint per run on the
test episodes (the one picked on validation episodes), not a curve of them.

| metric       | per test episode                                   | from ``episodes.csv``  |
|--------------|----------------------------------------------------|------------------------|
| ``return``   | the mean per-UAV return                            | ``episode_return``     |
| ``coverage`` | explored cells at the last step / L*L              | ``coverage_final``     |
| ``repaired`` | repair events                                      | ``repaired``           |
| ``healthy_100`` | healthy UAVs at step 100 (where recorded)       | ``healthy_100``        |

Example:
    >>> rows = {"episode_return": [1.0, 2.0], "coverage_final": [450, 900], "repaired": [3, 4]}
    >>> # (the report reads these columns with ergn_rl.evaluation.plots.read_csv)
    >>> out = marl_eval_json({"ergn": [{"seed": 0, "frames": 800, "episodes": rows}]}, cells=900)
    >>> out["uav_exploration"]["L30_N10"]["ergn"]["run_0"]["absolute_metrics"]["coverage"]
    [0.5, 1.0]
"""

from __future__ import annotations

#: marl-eval metric name -> (episodes.csv column, divide by the map's cells)
METRICS = {"return": ("episode_return", False), "coverage": ("coverage_final", True),
           "repaired": ("repaired", False), "healthy_100": ("healthy_100", False)}


def marl_eval_json(groups: dict[str, list[dict]], cells: int, env: str = "uav_exploration",
                   task: str = "L30_N10") -> dict:
    """``groups``: algorithm name -> runs, each ``{"seed", "frames", "episodes": columns}``
    (``episodes.csv``'s columns); returns the nested marl-eval dict for one env and task."""
    algorithms = {}
    for name, runs in groups.items():
        out = {}
        for run in runs:
            cols = run["episodes"]
            metrics = {m: [v / cells if scaled else v for v in cols[col]]
                       for m, (col, scaled) in METRICS.items() if col in cols}
            out[f"run_{run['seed']}"] = {
                "step_0": {"step_count": int(run["frames"]), **metrics},
                "absolute_metrics": {k: list(v) for k, v in metrics.items()}}
        algorithms[name] = out
    return {env: {task: algorithms}}

"""Greedy evaluation: one rollout returning the stacked trajectory, metrics as functions of it,
statistics with confidence intervals, and the plots of the paper's figures. Imports nothing
from ``ergn_rl.training``."""

from ergn_rl.evaluation.faults import fault_stats
from ergn_rl.evaluation.metrics import EvalResult, evaluate_policy
from ergn_rl.evaluation.rollout import rollout
from ergn_rl.evaluation.stats import diff_ci, mean_ci, t_critical

__all__ = ["EvalResult", "diff_ci", "evaluate_policy", "fault_stats", "mean_ci", "rollout",
           "t_critical"]

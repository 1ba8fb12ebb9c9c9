"""Greedy evaluation of a policy over many episodes, statistics with confidence intervals, and
the plots of the paper's figures."""

from ergn_rl.evaluation.rollout import EvalResult, evaluate_policy
from ergn_rl.evaluation.stats import mean_ci, t_critical

__all__ = ["EvalResult", "evaluate_policy", "mean_ci", "t_critical"]

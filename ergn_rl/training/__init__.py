"""The training pipeline, built from TorchRL parts: one loop, an algorithm part per method.

| file            | what it holds                                                           |
|-----------------|-------------------------------------------------------------------------|
| loop.py         | ``train()``: the loop, top to bottom, and the graceful stop             |
| experiment.py   | the run's pieces and its named steps (build, collect, update, log, ...) |
| algorithms/     | DQN, QMIX / VDN, MAPPO / IPPO: loss, data path, policy, update step     |
| builders.py     | exploration, loss + target updater, postproc, collector from the config |
| replay.py       | stored keys, buffer size (steps or GB), sequences and burn-in           |
| reward.py       | the TD target's reward shaping (one table of terms)                     |
| agent_done.py   | per-agent done flags for ``DQNLoss``                                    |
| n_step.py       | n-step returns                                                          |
| exploration.py  | epsilon-greedy with a scripted guide                                    |
| checkpoints.py  | what a training checkpoint holds, and resuming from one                 |
| progress.py     | metrics.csv, TorchRL loggers, progress bar / log lines                  |
| search.py       | ``python -m ergn_rl.search``: the plan, the study, the loop over trials |
| search_trial.py | one trial: its training (or resume), its validation score              |
| search_space.py | Hydra's Optuna sweeper syntax -> Optuna distributions, train overrides  |
| search_report.py| a search's trials.csv, best.yaml, importance and plots                  |
"""

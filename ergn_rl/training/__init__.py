"""The DQN training pipeline, built from TorchRL parts.

| file            | what it holds                                                           |
|-----------------|-------------------------------------------------------------------------|
| config.py       | validation of the resolved Hydra config (clear errors before any work)  |
| builders.py     | env, policy, exploration, replay buffer, loss, target updater, collector |
| agent_done.py   | postproc: root done flags -> per-agent flags, reward scaling             |
| checkpoint.py   | atomic, weights_only-safe checkpoints                                    |
| progress.py     | metrics.csv, TorchRL loggers, progress bar / log lines                   |
| loop.py         | the training loop (CleanRL-style, one readable function)                 |
"""

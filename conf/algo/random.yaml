# Scripted baseline (evaluation only): uniformly random actions.
name: random
scripted: true     # nothing to train: use `python -m ergn_rl.evaluate algo=random`

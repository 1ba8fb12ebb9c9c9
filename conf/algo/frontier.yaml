# Scripted baseline (evaluation only): greedy frontier explorer that also rescues faulty UAVs.
name: frontier
scripted: true     # nothing to train: use `python -m ergn_rl.evaluate algo=frontier`

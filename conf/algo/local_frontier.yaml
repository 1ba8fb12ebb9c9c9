# Scripted baseline (evaluation only): the frontier explorer with only what each UAV could know
# (its own cells, the maps and records shared within its communication component, the last known
# cells of the faulty UAVs it heard of). See ergn_rl/policies/local_frontier.py.
name: local_frontier
scripted: true     # nothing to train: use `python -m ergn_rl.evaluate algo=local_frontier`

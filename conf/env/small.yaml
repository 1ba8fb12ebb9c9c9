# A small scenario for tests, demos and quick experiments.
defaults:
  - paper
  - _self_
size: 8                # L
uavs: 3                # N
max_steps: 50          # episode length
batch: 8               # worlds stepped in parallel
fault_rate: 0.0        # the fault processes of paper.yaml, off
loss_prob: 0.0
link_drop: 0.0

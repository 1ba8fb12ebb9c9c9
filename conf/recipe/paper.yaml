# @package _global_
# The paper's method as published (Jiang et al. 2024: section 2.2.2's observation, eq. 20-23 and
# Algorithm 1): the environment's reward only, uniform epsilon-greedy, one-step TD with a
# periodically copied target network. What the paper leaves open is filled in and marked "open";
# docs/training.md lists every such choice.
recipe_name: paper        # recorded in config.yaml and sweep folder names

env:                       # the paper's observation: energy, status, binary x/y, explored patch,
                           # neighbours within comm_range by direction
  frontier_sensors: false  # no unexplored-fraction sensors
  near_offsets: false      # neighbours by direction only (plus a same-cell bucket)
  beacon_radius: 0         # no beacons

explore:
  eps_init: 0.9            # open: the paper gives the decay (eq. 20), not its start
  eps_end: 0.05            # open
  eps_frames: 400_000      # open: linear over the first half of training
  guide: random            # eq. 21: a uniformly random action with probability epsilon
  guide_uniform: 1.0       # unused with guide=random

td:
  gamma: 0.95              # open: the paper gives no discount
  n_step: 1                # eq. 23: reward + gamma * max target_Q (one step)
  double_dqn: false        # eq. 23: max over the target network's Q-values
  loss: l2                 # eq. 23: squared TD error
  target_update: hard      # Algorithm 1 line 29: "from time to time copy weights into the target"
  tau: 0.005               # unused with target_update=hard
  hard_update_interval: 200  # open: updates between copies
  margin_coef: 0.0         # weight of a large-margin term toward the guide's actions (0: off; recipe guide_margin)
  margin: 0.8              # that term's margin (DQfD's 0.8), with margin_coef > 0

reward:
  scale: 0.1               # open: a constant factor (the target's scale only, not its shape)
  team: 0.0                # each UAV's own reward (eq. 1-4)
  rescuer_bonus: 0.0       # no rescue credit beyond the environment's reward
  stranded_bonus: 0.0

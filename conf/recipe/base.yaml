# @package _global_
# The base recipe (the seventh pilot's settings, the plain command's recipe until guide_margin
# replaced it): the paper's DQN with a scripted guide for exploration, credit for rescues, a team
# share of the reward, three-step returns and three observation additions. Each no_* recipe
# removes one of these; `paper` removes them all; `guide_margin` (the default) adds the margin
# term toward the guide's actions. Runs trained before the rename recorded `default`: the
# reports read that as `base`.
recipe_name: base          # recorded in the run's config.yaml and in sweep folder names

env:                       # observation additions beyond the paper's section 2.2.2
  frontier_sensors: true   # 4 directional unexplored-fraction sensors of reach env.sense_radius
  near_offsets: true       # neighbours within one cell at their exact offset (9 buckets), not only by direction
  beacon_radius: 15        # offsets to the nearest healthy / faulty UAV within 15 cells (0: off)

explore:                   # epsilon-greedy (paper eq. 20-21, per world-step)
  eps_init: 0.9            # epsilon when learning starts (1.0 while the buffer fills)
  eps_end: 0.05            # epsilon floor
  eps_frames: 400_000      # world-steps over which epsilon decays linearly to the floor
  guide: frontier          # where exploratory actions come from: random (uniform) | frontier (scripted guide)
  guide_uniform: 0.3       # with guide=frontier: share of exploratory actions kept uniform

td:                        # the TD target and the target network
  gamma: 0.95              # discount (0.99 left the Q-values far from converged at this budget)
  n_step: 3                # n-step returns (1 = one-step DQN, the paper); seq_len > 1 needs 1
  double_dqn: true         # double DQN: the online net picks the next action, the target net values it
  loss: l2                 # l2 (squared TD error, paper eq. 23) | smooth_l1 | l1
  target_update: soft      # soft (Polyak, tau) | hard (copy every hard_update_interval updates)
  tau: 0.005               # soft update rate
  hard_update_interval: 200  # updates between hard target copies (with target_update=hard)
  margin_coef: 0.0         # weight of a large-margin term toward the guide's actions (0: off; recipe guide_margin)
  margin: 0.8              # that term's margin (DQfD's 0.8), with margin_coef > 0

reward:                    # the TD target's reward; the environment's reward is logged unchanged
  scale: 0.1               # every term is multiplied by this
  team: 0.5                # weight of the swarm-mean reward in each UAV's target, in [0, 1]
  rescuer_bonus: 30.0      # bonus to a rescuer per UAV it repaired this step (3 new cells' worth)
  stranded_bonus: 30.0     # extra bonus per repaired UAV that was already faulty when the step began

# ergn_rl training config. Compose groups on the command line, e.g.
#   python -m ergn_rl.train algo=ergn_lstm env.uavs=10
#   python -m ergn_rl.train -m algo=dqn,dgn,ergn,ergn_lstm seed=0,1,2
defaults:
  - algo: ergn_lstm        # dqn | dgn | ergn | ergn_lstm (the model and its hyperparameters)
  - env: paper             # the scenario: SCENARIO.md's fields plus `batch`
  - logger: csv            # csv | wandb | tensorboard | none
  - collector: sync        # sync | multi_sync
  - _self_

seed: 0                    # seeds torch, the environments and the exploration noise
device: auto               # cpu | cuda | auto (cuda when available)
resume: null               # path to a checkpoint (.pt) or a run directory to continue from
threads: 0                 # torch intra-op threads; 0 keeps torch's default

train:
  total_frames: 800_000    # world-steps to collect (4,000 episodes of 200 steps, the paper's scale)
  frames_per_batch: 1600   # world-steps per collector batch (rounded up to a multiple of env.batch)
  init_random_frames: 8000 # uniformly random actions before learning starts
  buffer_size: 100_000     # replay capacity in world-steps (each holds all N agents)
  storage: tensor          # tensor (RAM) | memmap (disk-backed, LazyMemmapStorage)
  sampler: uniform         # uniform | prioritized (needs torchrl's C++ extension; see docs)
  batch_size: 128          # world-steps per gradient step
  seq_len: 1               # ergn_lstm: train on runs of this many consecutive steps (the LSTM unrolls
                           # from the stored state at each run's start); 1 = single transitions
  burn_in: 0               # with seq_len > 1: extra steps before each run, unrolled without loss to
                           # refresh its stale stored state with the current weights (R2D2)
  updates_per_batch: 20    # gradient steps per collector batch (20 x 128 / 1600: each frame replayed 1.6 times)
  n_step: 3                # n-step returns: each transition looks this many steps ahead (TD target
                           # sum_k gamma^k r_{t+k} + gamma^n max Q(s_{t+n})); 1 = one-step DQN (the paper);
                           # 3 beat 1 in the fifth report (results.md); seq_len > 1 needs n_step=1
  gamma: 0.95              # discount (0.99 left the Q-values far from converged at this budget: see results.md)
  lr: 3.0e-4               # Adam learning rate
  lr_end: null             # anneal lr linearly to this by total_frames (from init_random_frames); null = constant
  weight_decay: 0.0        # Adam weight decay
  max_grad_norm: 10.0      # gradient clipping (L2 norm); null disables
  loss: l2                 # l2 (squared TD error, paper eq. 23) | smooth_l1 | l1
  double_dqn: true         # double DQN targets
  target_update: soft      # soft (Polyak, tau) | hard (copy every hard_update_interval updates)
  tau: 0.005               # soft update rate
  hard_update_interval: 200  # updates between hard target copies (paper Algorithm 1 line 29)
  reward_scale: 0.1        # rewards are multiplied by this before the TD target (1.0 = raw)
  team_reward: 0.5         # weight of the swarm-mean reward in each UAV's TD target, in [0, 1]
  rescue_bonus: 0.0        # TD-target bonus to every UAV of a world per repair event in it (env reward units)
  partner_bonus: 0.0       # TD-target bonus per step to each healthy UAV with a healthy partner
                           # within rescue range (a dense signal for rescue pairs)
  rescuer_bonus: 30.0      # TD-target bonus to a rescuer per UAV it repaired this step (3 new cells)
  rescuer_bonus_end: null  # anneal rescuer_bonus linearly to this by total_frames (as lr_end); null = constant
  stranded_bonus: 30.0     # extra TD-target bonus to a rescuer per repaired UAV that was already
                           # faulty when the step began (a stranded UAV reached, not a same-step catch)
  strand_penalty: 0.0      # TD-target penalty to a UAV that ran dry and was not repaired
  global_weight: 1.0       # weight of the global term (explored - L*L) / global_scale in the TD target
  eps_init: 0.9            # epsilon at the start (paper eq. 20-21)
  eps_end: 0.05            # epsilon floor
  eps_frames: 400_000      # world-steps over which epsilon decays linearly to the floor
  explore_policy: frontier # where exploratory actions come from: random | frontier (scripted guide)
  explore_uniform: 0.3     # with explore_policy=frontier: share of exploratory actions kept uniform
  checkpoint_every: 100_000  # world-steps between periodic checkpoints; 0 = final only
  log_every: 1             # collector batches between metric log lines
  progress: auto           # auto (bar on a terminal, log lines otherwise) | bar | lines | off

eval:
  episodes: 20             # greedy evaluation episodes at the end of training; 0 disables

hydra:
  run:
    dir: outputs/${algo.name}/${now:%Y-%m-%d_%H-%M-%S}
  sweep:
    dir: multirun/${now:%Y-%m-%d_%H-%M-%S}
    subdir: ${hydra.job.num}_${algo.name}_s${seed}
  job:
    chdir: false

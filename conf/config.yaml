# ergn_rl training config. Compose groups on the command line, e.g.
#   python -m ergn_rl.train algo=ergn_lstm env.uavs=10
#   python -m ergn_rl.train algo=dgn recipe=paper
#   python -m ergn_rl.train -m algo=dqn,dgn,ergn,ergn_lstm seed=0,1,2
# Every field's type and allowed range is checked by ergn_rl/config/schema.py (one table).
defaults:
  - algo: ergn_lstm        # dqn | dgn | ergn | ergn_lstm (DQN variants) | qmix | vdn | mappo | ippo
                           # (with algo.body=mlp|dgn|ergn|ergn_lstm); the model and its hyperparameters
  - env: paper             # the scenario: the rule fields of docs/environment.md plus `batch`
  - logger: csv            # csv | wandb | tensorboard | none
  - collector: sync        # sync | multi_sync | ray
  - speed: exact           # exact (bit for bit) | fast (fused Adam, plain kernels; see docs/benchmarks.md)
  - _self_
  - recipe: guide_margin   # the training recipe: observation, exploration, TD target, reward
                           # (conf/recipe/: guide_margin, the best for every DQN variant | base |
                           # paper | no_* ablations of base | ...; see docs/training.md)

seed: 0                    # seeds torch, the environments and the exploration noise
device: auto               # cpu | cuda | cuda:K | auto (cuda when available)
resume: null               # path to a checkpoint (.pt) or a run directory to continue from
overwrite: false           # true: a run directory that already holds a run is moved aside to
                           # RUN.replaced-<time> first (false: such a directory is refused)
threads: 0                 # torch intra-op threads; 0 keeps torch's default

loop:                      # what the training loop does, and how often
  total_frames: 800_000    # world-steps to collect (4,000 episodes of 200 steps, the paper's scale)
  frames_per_batch: 1600   # world-steps per collector batch (rounded up to a multiple of env.batch)
  init_random_frames: 8000 # uniformly random actions before learning starts
  updates_per_batch: 20    # gradient steps per collector batch (20 x 128 / 1600: each frame replayed 1.6 times)
  checkpoint_every: 100_000  # world-steps between periodic checkpoints; 0 = final only
  exact_resume: true       # last.pt also holds the replay buffer, the worlds and every RNG, so a resumed
                           # run continues bit for bit (false: weights only, the buffer refills; docs/training.md)
  log_every: 1             # collector batches between metric log lines
  progress: auto           # auto (bar on a terminal, log lines otherwise) | bar | lines | off

optim:                     # Adam on the squared TD error
  lr: 3.0e-4               # Adam learning rate
  max_grad_norm: 10.0      # gradient clipping (L2 norm); null disables

replay:                    # TorchRL replay buffer of world-steps (each row holds all N agents)
  buffer_size: 100_000     # capacity in world-steps
  buffer_gb: null          # or: capacity from a memory budget in GB (null: use buffer_size)
  storage: tensor          # tensor (RAM, LazyTensorStorage) | memmap (disk, LazyMemmapStorage)
  sampler: uniform         # uniform | prioritized (needs torchrl's C++ extension; see docs)
  batch_size: 128          # world-steps per gradient step
  seq_len: 1               # ergn_lstm: train on runs of this many consecutive steps (the LSTM unrolls
                           # from the stored state at each run's start); 1 = single transitions
  burn_in: 0               # with seq_len > 1: extra steps before each run, unrolled without loss to
                           # refresh its stale stored state with the current weights (R2D2)

eval:
  episodes: 20             # greedy evaluation episodes at the end of training; 0 disables
  seed: null               # their seed; null: the run's seed + 10000 (777 = validation episodes)

hydra:
  run:
    dir: outputs/${algo.name}/${run_stamp:}   # start time, pid and a random suffix: unique
  sweep:
    dir: multirun/${now:%Y-%m-%d_%H-%M-%S}
    subdir: ${hydra.job.num}_${algo.name}_${recipe_name}_s${seed}
  job:
    chdir: false

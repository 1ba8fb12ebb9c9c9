algo:
  name: mappo
  scripted: false
  body: ergn
  hidden: 64
  gat_layers: 1
  heads: 1
  q_hidden: []
  skip: false
  dueling: false
  lstm_hidden: 64
  lstm_layers: 1
  lstm_position: after_gat
  lstm_cell: tanh
  ppo:
    gamma: 0.99
    lmbda: 0.95
    clip_epsilon: 0.2
    entropy_coef: 0.01
    critic_coef: 1.0
    clip_value: 0.2
    loss_critic: l2
    value_norm: popart
    epochs: 15
    minibatches: 1
    lr: 0.0005
    adam_eps: 1.0e-05
    max_grad_norm: 10.0
    critic_hidden: 64
    critic_depth: 2
env:
  size: 30
  uavs: 10
  max_steps: 200
  comm_range: 4.0
  explore_radius: 0
  energy_init:
  - 20
  - 40
  energy_cost: 1
  rescue_range: 1.0
  rescue_energy: 20
  new_cell_reward: 10.0
  barrier_penalty: 10.0
  global_scale: 100.0
  view_radius: 1
  sense_radius: 15
  position_bits: 6
  beacon_radius: 15
  unexplored_beacon_radius: 0
  frontier_sensors: true
  near_offsets: true
  fault_rate: 0.0
  loss_prob: 0.0
  link_drop: 0.0
  batch: 32
logger:
  backend: csv
  project: ergn_rl
collector:
  kind: sync
  workers: 1
speed:
  fused_adam: false
  fast_kernels: false
  autocast: null
seed: 1
device: auto
resume: null
overwrite: false
threads: 1
loop:
  total_frames: 800000
  frames_per_batch: 1600
  init_random_frames: 8000
  updates_per_batch: 20
  checkpoint_every: 100000
  exact_resume: true
  log_every: 1
  progress: lines
optim:
  lr: 0.0003
  max_grad_norm: 10.0
replay:
  buffer_size: 100000
  buffer_gb: null
  storage: tensor
  sampler: uniform
  batch_size: 128
  seq_len: 1
  burn_in: 0
eval:
  episodes: 0
  seed: null
recipe_name: no_rescue_credit
explore:
  eps_init: 0.9
  eps_end: 0.05
  eps_frames: 400000
  guide: frontier
  guide_uniform: 0.3
td:
  gamma: 0.95
  n_step: 3
  double_dqn: true
  loss: l2
  target_update: soft
  tau: 0.005
  hard_update_interval: 200
  margin_coef: 0.0
  margin: 0.8
reward:
  scale: 0.1
  team: 0.5
  rescuer_bonus: 0.0
  stranded_bonus: 0.0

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
  frontier_sensors: true
  near_offsets: true
  fault_rate: 0.0
  loss_prob: 0.0
  link_drop: 0.0
  batch: 32
algo:
  name: local_frontier
  scripted: true
checkpoint: null
episodes: 500
seed: 12345
device: auto
gif: false
gif_every: 1
label: null
out_dir: docs/results/best_recipe/evaluations/local_frontier
act_epsilon: 0.0

# A small search for tests, demos and quick experiments: DQN on env=small, a few hundred
# world-steps per trial (a trial trains in seconds).
#   python -m ergn_rl.search space=small n_trials=4 val_episodes=4
base:
  - algo=dqn
  - env=small
  - loop.total_frames=400
  - loop.frames_per_batch=200
  - loop.init_random_frames=200
  - loop.checkpoint_every=200
  - replay.buffer_size=2000
  - explore.eps_frames=200
  - algo.hidden=32
  - algo.q_hidden=[32]
params:
  td.gamma: interval(0.8, 0.99)
  optim.lr: tag(log, interval(1.0e-4, 1.0e-2))
  replay.batch_size: choice(16, 32)
  loop.updates_per_batch: range(2, 4)

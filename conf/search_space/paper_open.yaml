# The choices recipe=paper leaves open (each marked "open" in conf/recipe/paper.yaml, and the
# optimiser, batch and buffer the paper does not give), for ERGN-LSTM at the paper's budget. The
# ranges hold recipe=paper's value and the usual published ones (Nature DQN, Rainbow,
# Dopamine). The fixed parts of the paper's method come from recipe=paper unchanged: its
# observation, one-step TD, a hard target copy, uniform epsilon-greedy, the environment's reward.
#   python -m ergn_rl.search space=paper_open                  (docs/training.md#searching)
base:                                    # every trial's fixed train overrides
  - algo=ergn_lstm
  - recipe=paper
  - loop.total_frames=800000             # 4,000 episodes of 200 steps (Figures 8-9)
params:                                  # field: distribution (Hydra's Optuna sweeper syntax)
  td.gamma: interval(0.8, 0.999)                      # paper 0.95; DQN 0.99
  reward.scale: tag(log, interval(0.01, 1.0))         # paper 0.1; 1 = the env's reward as it is
  explore.eps_init: interval(0.5, 1.0)                # paper 0.9; DQN 1.0
  explore.eps_end: interval(0.0, 0.2)                 # paper 0.05; DQN 0.1, Dopamine 0.01
  explore.eps_frames: tag(log, interval(16000, 800000))  # paper 400k; DQN's 2 % of training = 16k
  td.hard_update_interval: tag(log, interval(50, 10000))  # updates between copies: paper 200, DQN 10k
  optim.lr: tag(log, interval(1.0e-5, 3.0e-3))        # paper 3e-4; DQN 2.5e-4, Rainbow 6.25e-5
  replay.batch_size: choice(32, 64, 128, 256)         # world-steps (N UAVs each): paper 128; DQN 32
  loop.updates_per_batch: tag(log, interval(5, 50))   # per 1,600 world-steps: paper 20 (replay
                                                      # ratio 1.6 at batch 128); DQN's ratio 8 =
                                                      # 50 at batch 256 (capped there: cost)
  replay.buffer_size: choice(25000, 50000, 100000, 200000)  # world-steps: paper 100k

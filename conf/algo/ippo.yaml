# IPPO (de Witt et al. 2020, "Is Independent Learning All You Need in the StarCraft Multi-Agent
# Challenge?"): MAPPO with a local critic. TorchRL's IPPOLoss, GAE and PopArtValueNorm; a
# categorical actor over one of the package's bodies (parameters shared by the UAVs) and a
# critic reading each UAV's own observation. Hyperparameters: MAPPO's (Yu et al. 2022 run IPPO
# with them). The observation and the per-UAV training reward are the
# recipe's (as for the value-based rows); explore.*, td.*, replay.*, optim.* and
# loop.init_random_frames / updates_per_batch do not apply. See docs/training.md, "Algorithms".
# [paper] = the MAPPO paper's default (Yu et al. 2022; its code's onpolicy/config.py).
name: ippo
scripted: false    # a learned policy
body: mlp          # the actor: mlp (the literature's) | dgn | ergn | ergn_lstm (ERGN + PPO: algo.body=ergn)
hidden: 64         # [paper] body width (hidden_size 64)
gat_layers: 1      # [paper] dense layers after the input layer (layer_N 1); attention layers for dgn/ergn
heads: 1           # attention heads (dgn, ergn, ergn_lstm)
q_hidden: []       # hidden widths of the head before the logits ([paper]: a linear action layer)
skip: false        # the head reads the last stage only ([paper] MLP); true: every stage's output
dueling: false     # (not for a policy head)
lstm_hidden: 64    # ergn_lstm body only ([paper] recurrent width = hidden_size)
lstm_layers: 1     # ergn_lstm body only
lstm_position: after_gat  # ergn_lstm body only
lstm_cell: tanh    # ergn_lstm body only
ppo:
  gamma: 0.99          # [paper] discount
  lmbda: 0.95          # [paper] GAE lambda
  clip_epsilon: 0.2    # [paper] PPO clip
  entropy_coef: 0.01   # [paper] entropy coefficient
  critic_coef: 1.0     # [paper] value loss coefficient
  clip_value: 0.2      # [paper] clipped value loss (use_clipped_value_loss, clip_param 0.2); null: off
  loss_critic: l2      # the paper's Huber (delta 10) on PopArt-normalised values is quadratic in practice
  value_norm: popart   # [paper] value normalisation: popart (TorchRL's PopArtValueNorm) | none
  epochs: 15           # [paper] PPO epochs per batch (MPE)
  minibatches: 1       # [paper] minibatches per epoch
  lr: 5.0e-4           # [paper] Adam learning rate (actor and critic)
  adam_eps: 1.0e-5     # [paper] Adam epsilon
  max_grad_norm: 10.0  # [paper] gradient clipping
  critic_hidden: 64    # [paper] critic width
  critic_depth: 2      # [paper] critic hidden layers (input layer + layer_N 1), ReLU

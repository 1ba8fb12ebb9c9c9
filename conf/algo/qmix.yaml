# QMIX (Rashid et al. 2018): TorchRL's QMixerLoss with a QMixer over the per-UAV Q networks.
# The data path, exploration, TD target and optimiser are the recipe's (as for algo=dqn): a row
# differs from the value-based rows in the method alone. See docs/training.md, "Algorithms".
name: qmix
scripted: false    # a learned policy
body: mlp          # the per-UAV Q network: mlp (the dqn variant's chain) | dgn | ergn | ergn_lstm
mixing_embed_dim: 32  # [paper] the mixing network's hidden width (Rashid et al. 2018: 32 units)
hidden: 128        # body width (the value-based rows' 128)
gat_layers: 1      # dense (mlp) or attention layers
heads: 1           # attention heads (dgn, ergn, ergn_lstm)
q_hidden: [128]    # hidden widths of the Q head MLP
skip: true         # the head reads every stage's output (as the value-based rows' networks)
dueling: false     # dueling Q head
lstm_hidden: 64    # ergn_lstm body only
lstm_layers: 1     # ergn_lstm body only
lstm_position: after_gat  # ergn_lstm body only
lstm_cell: tanh    # ergn_lstm body only

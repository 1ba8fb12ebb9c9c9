# DQN baseline: encoder -> MLP -> Q, no communication (paper's DQN).
name: dqn
scripted: false    # a learned policy
hidden: 128        # encoder width (eq. 5)
gat_layers: 1      # unused by dqn (kept so every variant has the same fields)
heads: 1           # unused by dqn
q_hidden: [128]    # hidden widths of the Q head MLP
dueling: false     # dueling Q head: state value + mean-free advantages (Wang et al. 2016)
lstm_hidden: 128   # unused by dqn
lstm_layers: 1     # unused by dqn
lstm_position: after_gat  # unused by dqn
lstm_cell: tanh    # unused by dqn

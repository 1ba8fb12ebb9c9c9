# ERGN-LSTM: encoder -> rescue-group mask -> graph attention -> LSTM -> Q (paper's full model).
name: ergn_lstm
scripted: false    # a learned policy
hidden: 128        # encoder width (eq. 5)
gat_layers: 1      # stacked graph-attention layers (eq. 11-14)
heads: 1           # attention heads (the paper uses 1)
q_hidden: [128]    # hidden widths of the Q head MLP
dueling: false     # dueling Q head: state value + mean-free advantages (Wang et al. 2016)
lstm_hidden: 64    # LSTM state width (stored with every transition, so it sets replay memory)
lstm_layers: 1     # LSTM layers
lstm_position: after_gat  # after_gat (default) | before_gat (paper Algorithm 1: LSTM, then GAT on concat(H, C))
lstm_cell: tanh    # memory feature concat(H, tanh(C)); raw = concat(H, C) as in Figure 5 (C is unbounded)

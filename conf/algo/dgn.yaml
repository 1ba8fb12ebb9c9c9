# DGN baseline: encoder -> graph attention over adjacency + self -> Q.
name: dgn
scripted: false    # a learned policy
hidden: 128        # encoder width (eq. 5)
gat_layers: 1      # stacked graph-attention layers (eq. 11-14)
heads: 1           # attention heads (the paper uses 1)
q_hidden: [128]    # hidden widths of the Q head MLP
dueling: false     # dueling Q head: state value + mean-free advantages (Wang et al. 2016)
lstm_hidden: 128   # unused by dgn
lstm_layers: 1     # unused by dgn
lstm_position: after_gat  # unused by dgn
lstm_cell: tanh    # unused by dgn

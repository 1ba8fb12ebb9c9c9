# How the update is computed. `exact` (the default) gives every committed result bit for bit;
# `fast` (conf/speed/fast.yaml) trades the last bits for time. docs/benchmarks.md has the
# measurements and the learning check each switch must pass before it may become a default.
# MAPPO reads fast_kernels only and IPPO none (both keep their own Adam, in float32); QMIX and
# VDN (TorchRL's QMixerLoss) read fused_adam and autocast.
fused_adam: false        # Adam's fused kernel (the same update to float rounding, not bit for bit)
fast_kernels: false      # DQN family: the loss's LSTM step as torch.lstm_cell and its
                         # attention as a plain softmax (FusedDQNLoss(exact=False)); MAPPO: the
                         # critic's first layer reads the global state once per world, not once
                         # per UAV (the same parameters); both equal to float rounding
autocast: null           # null | bf16: the loss's forward under bfloat16 autocast (AMX CPUs, CUDA)

# How the update is computed. `exact` (the default) gives every committed result bit for bit;
# `fast` (conf/speed/fast.yaml) trades the last bits for time. docs/benchmarks.md has the
# measurements and the learning check each switch must pass before it may become a default.
fused_adam: false        # Adam's fused kernel (the same update to float rounding, not bit for bit)
fast_kernels: false      # the loss's LSTM step as torch.lstm_cell and its attention as a plain softmax
                         # (FusedDQNLoss(exact=False): equal to float rounding)
autocast: null           # null | bf16: the loss's forward under bfloat16 autocast (AMX CPUs, CUDA)

# TorchRL TensorboardLogger (needs `pip install tensorboard`).
backend: tensorboard
project: ergn_rl       # experiment group name

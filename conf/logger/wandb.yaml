# Weights & Biases through TorchRL's WandbLogger. Offline unless you set mode=online.
backend: wandb
project: ergn_rl       # wandb project
mode: offline          # offline (no network needed; `wandb sync` later) | online

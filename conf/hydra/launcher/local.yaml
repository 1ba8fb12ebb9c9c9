# Local parallel sweeps via hydra-joblib-launcher: python -m ergn_rl.train -m hydra/launcher=local ...
defaults:
  - joblib
n_jobs: 2              # runs in parallel (each sets threads; keep n_jobs * threads <= cores)

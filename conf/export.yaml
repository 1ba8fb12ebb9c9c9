# ergn_rl ONNX export:  python -m ergn_rl.export checkpoint=PATH out=FILE.onnx
# One file per checkpoint, any swarm size N (see docs/deployment.md for the graph interface).
defaults:
  - override hydra/job_logging: none     # no log file (and no output directory: see hydra below)
  - _self_

checkpoint: ???        # a training checkpoint (.pt), e.g. docs/results/runs/3_ergn_lstm_s0/policy.pt
out: ???               # the .onnx file to write
n_agents_example: null # the swarm size traced with (null: the trained N; any N runs afterwards)
max_agents: 1024       # upper bound of the dynamic N (the rescue mask is exact up to it)
opset: null            # ONNX opset (null: the exporter's default, 20 with torch 2.13)
verify: true           # replay a greedy torch episode through onnxruntime and compare the actions
verify_uavs: null      # swarm size of that check (null: the trained N)
seed: 0                # seed of the verification episode

hydra:
  run:
    dir: .
  output_subdir: null

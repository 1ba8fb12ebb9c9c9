# ergn_rl evaluation config:  python -m ergn_rl.evaluate checkpoint=PATH episodes=100
# With a checkpoint, the scenario is the one it was trained on; any env.* given on the command
# line (e.g. env.uavs=20) replaces that field. Without one, pick a scripted algo (random, frontier).
defaults:
  - env: paper         # used for scripted policies; for checkpoints only explicit env.* overrides
  - optional algo: null  # algo=random | algo=frontier for the scripted baselines
  - _self_

checkpoint: null       # a .pt file or a training run directory (uses checkpoints/last.pt)
episodes: 100          # greedy episodes, all stepped at once as one batch of worlds
seed: 12345            # evaluation seed (different from training seeds)
device: auto           # cpu | cuda | auto
gif: true              # record world 0 as episode.gif (and its last frame as final_frame.png)
gif_every: 1           # keep every k-th frame in the GIF (the last one always)
label: null            # name of this policy in summary.json and reports (default: the algo)
out_dir: null          # where to write the outputs (default: the Hydra run directory)
act_epsilon: 0.0       # each UAV's action replaced by a random one with this probability (0: greedy)

hydra:
  run:
    dir: outputs/eval/${run_stamp:}

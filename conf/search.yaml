# ergn_rl search config:  python -m ergn_rl.search space=paper_open
# A TPE search over the distributions of a search space; each trial is one run of
# `python -m ergn_rl.train`, scored on validation episodes (docs/training.md#searching). Any other
# override on the command line (algo=dgn, env.uavs=5 ...) is a fixed train override of every trial;
# params.FIELD=DISTRIBUTION searches one more field, ~params.FIELD leaves one of the space's fixed.
# Every field's rule is SEARCH_FIELDS in ergn_rl/config/schema.py.
space: paper_open    # conf/search_space/<space>.yaml: fixed train overrides (base) and distributions (params)
params: {}           # more distributions, from params.FIELD=DISTRIBUTION on the command line
fixed: []            # more fixed train overrides, from the command line's other overrides
n_trials: 30         # completed trials of the whole study: a rerun runs only the remainder
jobs: 2              # trials trained at a time
threads: 1           # torch threads of each trial (and of the validation episodes)
sampler_seed: 0      # the TPE sampler's seed
seed_offset: 1000    # trial n trains with seed=seed_offset+n (keep confirmation runs on other seeds)
val_episodes: 100    # validation episodes of each trial's final checkpoint
val_seed: 777        # their seed: ergn_rl.select's validation seed (never the test seed 12345)
keep_replay: false   # false: a finished trial's replay dump (checkpoints/replay_*) is deleted
report_only: false   # true: write the tables and plots of the existing study, train nothing
keep_copy: null      # a path (.db): the study is copied there after every trial, and a sweep folder
                     # without optuna.db starts from it (a search that outlives its machine)

hydra:
  run:
    dir: multirun/search/${space}   # the sweep folder: optuna.db, trials/<n>/, the tables and plots
  job:
    chdir: false

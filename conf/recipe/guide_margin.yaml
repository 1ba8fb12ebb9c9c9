# @package _global_
# recipe=base plus learning from the frontier guide's actions: the guide decides for every UAV
# at every step, its action is stored beside the action taken, and each update adds DQfD's
# large-margin term (Hester et al. 2018, eq. 2) toward it to the TD loss. The greedy policy
# still acts on the local observation alone; the guide is not used at test time.
defaults:
  - base
  - _self_

recipe_name: guide_margin  # recorded in config.yaml and sweep folder names

td:
  margin_coef: 1.0         # DQfD's weight of the supervised term
  margin: 0.8              # DQfD's margin (about one new cell's worth of scaled reward)

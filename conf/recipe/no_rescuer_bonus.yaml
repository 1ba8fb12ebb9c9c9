# @package _global_
# Ablation: recipe=base with no bonus to the rescuer per repaired UAV (the stranded bonus stays).
defaults:
  - base
  - _self_

recipe_name: no_rescuer_bonus  # recorded in config.yaml and sweep folder names

reward:
  rescuer_bonus: 0.0       # no credit per repaired UAV

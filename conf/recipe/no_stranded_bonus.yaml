# @package _global_
# Ablation: recipe=base with no extra bonus for reaching a UAV that was already faulty.
defaults:
  - base
  - _self_

recipe_name: no_stranded_bonus  # recorded in config.yaml and sweep folder names

reward:
  stranded_bonus: 0.0      # no extra credit for a stranded UAV reached

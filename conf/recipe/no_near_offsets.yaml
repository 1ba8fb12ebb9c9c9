# @package _global_
# Ablation: recipe=base with neighbours by direction only, no exact offsets within one cell.
defaults:
  - base
  - _self_

recipe_name: no_near_offsets  # recorded in config.yaml and sweep folder names

env:
  near_offsets: false      # neighbours by direction only

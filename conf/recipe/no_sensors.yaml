# @package _global_
# Ablation: recipe=base with no frontier (unexplored-fraction) sensors in the observation.
defaults:
  - base
  - _self_

recipe_name: no_sensors    # recorded in config.yaml and sweep folder names

env:
  frontier_sensors: false  # sensors off

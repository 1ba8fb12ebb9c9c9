# @package _global_
# Ablation: recipe=default with no frontier (unexplored-fraction) sensors in the observation.
defaults:
  - default
  - _self_

recipe_name: no_sensors    # recorded in config.yaml and sweep folder names

env:
  frontier_sensors: false  # sensors off

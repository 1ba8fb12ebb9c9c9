# @package _global_
# Ablation: recipe=base with the paper's observation (no sensors, beacons or exact offsets), today's training otherwise.
defaults:
  - base
  - _self_

recipe_name: paper_obs     # recorded in config.yaml and sweep folder names

env:
  frontier_sensors: false  # sensors off
  near_offsets: false      # neighbours by direction only
  beacon_radius: 0         # beacons off

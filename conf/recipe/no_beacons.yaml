# @package _global_
# Ablation: recipe=base with no nearest-healthy / nearest-faulty beacons in the observation.
defaults:
  - base
  - _self_

recipe_name: no_beacons    # recorded in config.yaml and sweep folder names

env:
  beacon_radius: 0         # beacons off

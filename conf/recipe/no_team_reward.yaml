# @package _global_
# Ablation: recipe=base with each UAV's own reward, no swarm-mean share.
defaults:
  - base
  - _self_

recipe_name: no_team_reward  # recorded in config.yaml and sweep folder names

reward:
  team: 0.0                # each UAV's own reward

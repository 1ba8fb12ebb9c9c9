# @package _global_
# Ablation: recipe=base with neither rescue bonus (in case they only matter together).
defaults:
  - base
  - _self_

recipe_name: no_rescue_credit  # recorded in config.yaml and sweep folder names

reward:
  rescuer_bonus: 0.0       # no credit per repaired UAV
  stranded_bonus: 0.0      # no extra credit for a stranded UAV reached

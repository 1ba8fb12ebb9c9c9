# @package _global_
# Ablation: recipe=base with uniform exploratory actions instead of the frontier guide.
defaults:
  - base
  - _self_

recipe_name: no_guide      # recorded in config.yaml and sweep folder names

explore:
  guide: random            # uniform epsilon-greedy (eq. 21)

# @package _global_
# Ablation: recipe=base with one-step TD targets instead of three-step returns.
defaults:
  - base
  - _self_

recipe_name: one_step      # recorded in config.yaml and sweep folder names

td:
  n_step: 1                # one-step DQN target

# @package _global_
# recipe=no_rescue_credit trained four times as long: 3,200,000 world-steps (16,000 episodes of
# 200 steps). Named before its runs as the on-policy budget for MAPPO and IPPO: PPO learns from
# each batch once per epoch and throws it away, and the env is cheap, so the published PPO
# baselines train for many more steps than a replay-based method. no_rescue_credit is PPO's better
# recipe at 800,000 world-steps (under guide_margin both collapse to hovering). Everything else is
# no_rescue_credit's (a checkpoint every 100,000 world-steps for the selection).
defaults:
  - no_rescue_credit
  - _self_

recipe_name: no_rescue_credit_long

loop:
  total_frames: 3_200_000

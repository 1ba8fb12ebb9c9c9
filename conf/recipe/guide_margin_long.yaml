# @package _global_
# recipe=guide_margin trained three times as long: 2,400,000 world-steps (12,000 episodes of
# 200 steps). Named before its runs as an attempt at a learned decentralised swarm above the
# centralised frontier explorer (884.5 cells): the guide_margin runs' validation cells still rise
# at 800,000 world-steps. Everything else is guide_margin's (the exploration schedule reaches its
# floor at the same frame; a checkpoint every 100,000 world-steps for the selection).
defaults:
  - guide_margin
  - _self_

recipe_name: guide_margin_long

loop:
  total_frames: 2_400_000

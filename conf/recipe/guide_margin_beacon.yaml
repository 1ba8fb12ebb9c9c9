# @package _global_
# recipe=guide_margin with the unexplored beacon in the observation. Named before its runs as an
# attempt at a learned decentralised swarm above the centralised frontier explorer (884 cells at
# step 200). Hypothesis: the learned swarm falls behind the frontier explorer from step 50 on
# (557 cells at step 100, the frontier explorer 604) because beyond its 3 x 3 patch it only sees
# unexplored *fractions* in four rectangles, which say little once few cells are left; the beacon
# points at the nearest unexplored cell within 15 cells, from the same shared map the frontier
# sensors read. Everything else is guide_margin's.
defaults:
  - guide_margin
  - _self_

recipe_name: guide_margin_beacon

env:
  unexplored_beacon_radius: 15  # offset to the nearest unexplored cell within 15 cells (0: off)

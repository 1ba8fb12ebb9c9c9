# @package _global_
# recipe=guide_margin trained across fault conditions (docs/environment.md, "Fault parameters"):
# every world draws its own breakdown rate and link-drop rate uniformly from these ranges at each
# reset, so one policy meets the conditions of the robustness grid (scripts/robustness.sh). Lost
# UAVs (env.loss_prob) stay off in training: the grid tests them unseen.
defaults:
  - guide_margin
  - _self_

recipe_name: guide_margin_faults  # recorded in config.yaml and sweep folder names

env:
  fault_rate: [0.0, 0.02]  # random breakdowns: p drawn per world in [0, 0.02]
  link_drop: [0.0, 0.5]    # broken links: r drawn per world in [0, 0.5]

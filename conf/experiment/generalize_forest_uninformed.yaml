# @package _global_
# `generalize_forest` with one uninformed agent, PACNav's own setting.
defaults:
  - generalize_forest

env:
  uninformed: [2]

# @package _global_
# `generalize` with one uninformed agent (no waypoint in its observation): it must follow
# the others through maps it has never seen.
defaults:
  - generalize

env:
  uninformed: [3]

# @package _global_
# Thesis section 5.1, vision-based observations: no absolute position, 2D LiDAR
# sectors instead of the nearest columns; the track picked with world.track=1..4.
defaults:
  - override /sensor: lidar
  - override /world: random_columns

# What each track trains with: its budget (agent-steps, over which the learning rate
# decays) and its collision margin (m added to the 0.3 m radius in training; eval tests
# at 0.3 m). Typed train.total_timesteps or env.collision_margin replace them. The margin
# took track 3 from 77-93% (five seeds) to 95-97% (three), but track 1 from 96% to 0% and
# 73%: its straight line passes a 0.79 m gap (docs/results.md, "How close they fly").
per_track:
  "1": {budget: 40000000, collision_margin: 0.0}
  "2": {budget: 40000000, collision_margin: 0.0}
  "3": {budget: 60000000, collision_margin: 0.05}
  "4": {budget: 80000000, collision_margin: 0.05}

train:
  total_timesteps: ${oc.select:'per_track.${world.track}.budget',20000000}

env:
  n_agents: 4
  collision_margin: ${oc.select:'per_track.${world.track}.collision_margin',0.0}

world:
  track: "1"

reward:
  obstacle_avoidance:
    variant: lidar       # eq. 4.8: closest LiDAR point of each sector
    weight: -0.005       # eq. 4.8's value is ~20x the ESDF variant's per step
  separation:
    weight: -0.2         # 4x the default, as in full_state: agents keep apart at the
                         # waypoints (tracks 1, 2: 96%, 100% against 94%, 94%; docs/results.md).
                         # Raising the obstacle weight as well hurt LiDAR (track 1: 56%)

# @package _global_
# Thesis section 5.1, vision-based observations: no absolute position, 2D LiDAR
# sectors instead of the nearest columns; the track picked with world.track=1..4.
defaults:
  - override /sensor: lidar
  - override /world: random_columns

env:
  n_agents: 4

world:
  track: "1"

train:
  # Agent-steps per track, over which the learning rate decays (docs/results.md);
  # a typed train.total_timesteps replaces the track's.
  track_budgets: {"1": 40000000, "2": 40000000, "3": 60000000, "4": 80000000}
  total_timesteps: ${oc.select:'train.track_budgets.${world.track}',20000000}

reward:
  obstacle_avoidance:
    variant: lidar       # eq. 4.8: closest LiDAR point of each sector
    weight: -0.005       # eq. 4.8's value is ~20x the ESDF variant's per step
  separation:
    weight: -0.2         # 4x the default, as in full_state: agents keep apart at the
                         # waypoints (tracks 1, 2: 96%, 100% against 94%, 94%; docs/results.md).
                         # Raising the obstacle weight as well hurt LiDAR (track 1: 56%)

# Not set here: env.collision_margin=0.05 (train with 0.35 m spheres, test at 0.3 m)
# took track 3 to 97%, 97% and 95% (three seeds) and track 4 to 91% and 100%, but
# track 1 to 0% and 73% (docs/results.md, "How close they fly, and a margin in training").

# @package _global_
# One policy for forests it has never seen: 3 agents, every parallel world a forest of
# its own drawn afresh at each episode around the PACNav replica's density (104 trunks of
# 0.25 m in 50 x 50 m, thesis section 5.2; here 90 to 120 of 0.2 to 0.3 m), on a random
# track with a waypoint about every 5 m. Layout seeds come from the training stream,
# below the held-out range; the replica itself (seed 0) is never drawn.
defaults:
  - override /sensor: lidar
  - override /world: forest
  - override /reset: start
  # World-frame acceleration commands through the vehicle's own geometric layer: the
  # planner's student reached 89 to 100% on nine forest tracks of ten with them and a
  # label every fourth step, against 20 to 100% with body rates and every step
  # (docs/results.md).
  - override /dynamics: quadrotor_acceleration
env:
  n_agents: 3
  start_jitter: 0.1
  # 60 s: a track of 8 waypoints 6 m apart is 48 m, and at 1500 steps (30 s) every track
  # over ~30 m timed out for boids (39 of 100 episodes, 30 to 43 m; 91% succeed at 60 s)
  max_steps: 3000
world:
  track: random
  layouts: per_world
  regenerate_every: 1
  n_trees: [90, 120]
  trunk_radius: [0.2, 0.3]
  random_track:
    n_waypoints: [2, 8]
    segment_length: [4.0, 6.0]
    max_turn: 60.0
dynamics:
  frame: heading         # a[0:2] in the heading frame, as the observation
sensor:
  n_sectors: 12
  sector_obs: point
  n_neighbours: 2        # both others: the forest swarm is three
  frame: heading         # every vector turned with the body's yaw, and the accelerations below with it: 8 of 10 forest tracks at 95% or more, against 6 in the world frame
reward:
  obstacle_avoidance:
    variant: lidar
    weight: -0.005
train:
  total_timesteps: 60000000
  max_minutes: 60
  # PPO alone reaches 0 to 33% on the forest tracks; imitating boids (DAgger), 44 to 100%
  # on eight of ten, and PPO after it undid it within 1M steps (docs/results.md): the whole
  # budget imitates, the teacher's share of worlds falling to 0 over the first 3M steps,
  # then labelling every fourth step (as `generalize`).
  imitation:
    teacher: planner  # 99% of these episodes (boids 91%)
    # Each agent turned toward its velocity, as in generalize: 9 of 10 forest tracks at
    # 95% or more (track 6 at 94%) against 8 with the yaw held (docs/results.md)
    teacher_params:
      yaw: velocity
    steps: 60000000
    updates: 32
    buffer: 4000000
    teacher_share_span: 0.05
    label_every: 4

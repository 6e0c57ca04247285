# @package _global_
# One policy for maps it has never seen: every parallel world flies a layout of its own,
# drawn afresh at each episode around the thesis's density (100 columns in 20 x 20 m,
# section 5.1, here 80 to 120 of radius 0.15 to 0.25 m), on a random track of 1 to 4
# waypoints. Layout seeds come from the training stream, below the held-out range.
defaults:
  - override /sensor: lidar
  - override /world: random_columns
  - override /reset: start
env:
  n_agents: 4
  start_jitter: 0.1
world:
  track: random
  layouts: per_world
  regenerate_every: 1
  n_columns: [80, 120]
  column_radius: [0.15, 0.25]
  random_track:
    n_waypoints: [1, 4]
    segment_length: [4.0, 8.0]
    max_turn: 60.0
sensor:
  n_sectors: 12          # 30 deg sectors: the thesis's 60 deg ones hide gaps between columns
  sector_obs: point      # each sector's closest return as its x, y (where in the sector it lies)
  n_neighbours: 3        # the three nearest others: a fixed size that larger swarms keep
  neighbour_velocity: true  # and their velocities: agent contacts fell from 2-9 to 0-2 of 32 episodes
  waypoint_range: 8.0    # m, a farther waypoint is seen 8 m away, the longest segment trained on
  frame: heading         # every vector turned with the body's yaw: selection 91 and 92% (seeds 0, 1) against 68 to 78% in the world frame
reward:
  obstacle_avoidance:
    variant: lidar       # eq. 4.8: closest LiDAR point of each sector
    weight: -0.005
  separation:
    weight: -0.2
train:
  total_timesteps: 60000000
  max_minutes: 60
  # PPO alone learns no reactive avoidance here (3 to 7% in 60 min), and PPO after an
  # imitated policy undoes it within 1M steps (docs/results.md): the whole budget imitates
  # (DAgger) the privileged planner, which flies 98% of these episodes (boids 48%). The
  # teacher's share of worlds falls to 0 over the first 3M steps; from then on it labels
  # every fourth step only (40M steps in the hour instead of 16M, 69 and 77% against 44
  # and 53% at selection).
  imitation:
    teacher: planner
    # The teacher turns each agent toward its velocity, so that the heading frame looks
    # where the swarm flies on every segment: 93% on the held-out layouts against 88%
    # for the same seed with the yaw held (docs/results.md)
    teacher_params:
      yaw: velocity
    steps: 60000000
    updates: 32
    buffer: 4000000
    teacher_share_span: 0.05
    label_every: 4

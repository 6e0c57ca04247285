# The held-out suite: layouts, tracks, worlds and swarm sizes that no `generalize` run
# trains on, flown on the same seeded episodes by whoever flies them:
#   swarmkit eval run=<run dir> suite=heldout
#   swarmkit eval controller=boids sensor=lidar reward.obstacle_avoidance.variant=lidar suite=heldout
# Each case's overrides go after the command's own. Layout seeds from 1e9 on are never
# drawn in training. Run from the repository root: the mesh case reads
# tests/fixtures/mesh_forest.obj (written by tests/fixtures/make_mesh_forest.py).
episodes: 100
seed: 0
cases:
  # (a) 100 fresh random-column layouts at the thesis's density (100 columns of 0.2 m in
  # 20 x 20 m), each with a random track of 1 to 4 waypoints, 4 agents.
  columns:
    overrides: [world=random_columns, world.layouts=per_world, world.track=random,
                world.layout_seed=1000000000, world.n_columns=100, world.column_radius=0.2,
                env.n_agents=4, reset=start]
  # (b) the thesis's track 1 on its map (seed 0), zero-shot.
  thesis_track_1:
    overrides: [world=random_columns, world.layouts=shared, world.seed=0, "world.track=1",
                env.n_agents=4, reset=start]
  thesis_track_2:
    overrides: [world=random_columns, world.layouts=shared, world.seed=0, "world.track=2",
                env.n_agents=4, reset=start]
  thesis_track_3:
    overrides: [world=random_columns, world.layouts=shared, world.seed=0, "world.track=3",
                env.n_agents=4, reset=start]
  thesis_track_4:
    overrides: [world=random_columns, world.layouts=shared, world.seed=0, "world.track=4",
                env.n_agents=4, reset=start]
  # (c) the PACNav forest replica's ten tracks, 3 agents, 300 s per episode for their 40 m.
  forest_track_1:
    overrides: [world=forest, world.layouts=shared, "world.track=1", env.n_agents=3,
                env.max_steps=15000, reset=start]
  forest_track_2:
    overrides: [world=forest, world.layouts=shared, "world.track=2", env.n_agents=3,
                env.max_steps=15000, reset=start]
  forest_track_3:
    overrides: [world=forest, world.layouts=shared, "world.track=3", env.n_agents=3,
                env.max_steps=15000, reset=start]
  forest_track_4:
    overrides: [world=forest, world.layouts=shared, "world.track=4", env.n_agents=3,
                env.max_steps=15000, reset=start]
  forest_track_5:
    overrides: [world=forest, world.layouts=shared, "world.track=5", env.n_agents=3,
                env.max_steps=15000, reset=start]
  forest_track_6:
    overrides: [world=forest, world.layouts=shared, "world.track=6", env.n_agents=3,
                env.max_steps=15000, reset=start]
  forest_track_7:
    overrides: [world=forest, world.layouts=shared, "world.track=7", env.n_agents=3,
                env.max_steps=15000, reset=start]
  forest_track_8:
    overrides: [world=forest, world.layouts=shared, "world.track=8", env.n_agents=3,
                env.max_steps=15000, reset=start]
  forest_track_9:
    overrides: [world=forest, world.layouts=shared, "world.track=9", env.n_agents=3,
                env.max_steps=15000, reset=start]
  forest_track_10:
    overrides: [world=forest, world.layouts=shared, "world.track=10", env.n_agents=3,
                env.max_steps=15000, reset=start]
  # (d) case (a) with larger swarms.
  columns_8_agents:
    overrides: [world=random_columns, world.layouts=per_world, world.track=random,
                world.layout_seed=1000000000, world.n_columns=100, world.column_radius=0.2,
                env.n_agents=8, reset=start]
  columns_16_agents:
    overrides: [world=random_columns, world.layouts=per_world, world.track=random,
                world.layout_seed=1000000000, world.n_columns=100, world.column_radius=0.2,
                env.n_agents=16, reset=start]
  # (e) a mesh forest of tapered trunks and boulders, random tracks around them.
  mesh_forest:
    overrides: [world=mesh, world.path=tests/fixtures/mesh_forest.obj, world.track=random,
                world.floor_z=0.0, world.layout_seed=1000000000, env.n_agents=4, reset=start]

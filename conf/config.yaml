# swarmkit's defaults: one plugin per group, the reward terms as a named mapping.
# Experiments (conf/experiment/*.yaml) are applied with `+experiment=NAME`.
defaults:
  - dynamics: quadrotor
  - sensor: full_state
  - world: random_columns
  - reward: default
  - reset: checkpoint
  - controller: null   # a scripted controller, for `swarmkit eval controller=NAME`
  - algo: ppo
  - _self_

seed: 0                # master seed of the env's random draws (resets, randomization, noise)

env:
  n_worlds: 64         # worlds simulated in parallel
  n_agents: 4          # quadrotors per world, all driven by one shared policy
  dt: 0.02             # control step, s (thesis section 4.2.2)
  max_steps: 1500      # episode length limit, steps (thesis section 4.2.1)
  agent_radius: 0.3    # radius of the sphere that stands for a quadrotor, m (thesis Fig. 4.2)
  collision_margin: 0.0  # m added to agent_radius by every episode rule while training;
                       # `swarmkit eval` and `record` test at agent_radius unless it is given
  start_jitter: 0.0    # std of the noise added to each start position, m
  uninformed: []       # agents (index within a world) that do not observe the waypoint
  randomize_dynamics: true  # draw per-episode dynamics parameters (drag) at every reset
  obs_frames: 1        # frames of its observation each agent's policy sees, newest first
                       # (1: this step's alone; k: now, and obs_frame_every, 2x ... steps ago)
  obs_frame_every: 1   # steps between two of those frames

# Added to whichever world is chosen (read by the simulation, not the world plugin):
world:
  layouts: shared      # shared: every parallel world flies the world's one layout (the
                       # thesis); per_world: each draws its own from a seed (random_columns, forest)
  regenerate_every: 1  # per_world: episodes of a world between fresh layouts
  layout_seed: null    # null: seeds from the training stream (below 1e9); S: seeds S, S+1, ...
                       # (from 1e9 on held out for evaluation, refused by `swarmkit train`)
  random_track:        # world.track=random: a formation and waypoints per world and episode
    n_waypoints: [1, 4]          # count, fewest and most waypoints
    segment_length: [4.0, 8.0]   # m, shortest and longest segment
    max_turn: 60.0               # deg, largest change of heading at a waypoint
    waypoint_radius: 1.5         # m, tolerance of every waypoint
    height: [1.5, 1.5]           # m, lowest and highest flight height
    clearance: 1.0               # m from a fixed obstacle to a start or a waypoint centre
    bounds_clearance: 1.0        # m from the bounds to a start or a waypoint disk
    spacing: 1.5                 # m between neighbouring starts of the formation
    max_tries: 200               # draws of one track before it is given up with an error

train:
  total_timesteps: 20000000  # agent-steps of experience
  eval_every: 1000000  # agent-steps between deterministic evaluations (0: never)
  eval_episodes: 32    # seeded episodes per evaluation
  checkpoint_every: 2000000  # agent-steps between checkpoints (0: never)
  plot_every: 1        # path plot at every n-th evaluation (0: never)
  threads: 2           # torch and Numba threads of this job
  progress: true       # progress bar
  record_every: 50     # policy updates between recorded evaluation flights (0: never)
  stop_success: null   # stop once a deterministic evaluation reaches this success rate
  max_minutes: null    # stop after this much wall-clock time (the LR schedule still spans total_timesteps)
  select_top: 3        # models of the best evaluations flown again when training ends (0: none)
  select_episodes: 100 # episodes each of them and the final model fly then; the best becomes best/
  collision_margin_final: null  # m: env.collision_margin moves linearly to this over the span
                       # (null: constant); evaluations and the selection fly at this margin
  collision_margin_span: [0.0, 1.0]  # fractions of total_timesteps where that change begins, ends
  curriculum: null     # {param, stages, promote_at, window}: move a world generator parameter
                       # (param: n_columns, column_radius, n_trees ... or random_track.<field>)
                       # through stages (its unit; a value or [low, high]) when the success of
                       # the last `window` training episodes reaches `promote_at`; docs/worlds.md
  imitation: null      # {teacher, steps, ...}: the policy first imitates a controller plugin
                       # (boids, pacnav, waypoint) DAgger-style for `steps` agent-steps, then PPO
                       # goes on from it; docs/training.md
  init_from: null      # {run, checkpoint, critic_warmup}: start from a trained run's policy
                       # (best, final, latest or a .zip of it) instead of a random one;
                       # docs/training.md

per_track: {}          # an experiment's settings for each world.track, read by its other keys
                       # through interpolations (conf/experiment/lidar.yaml)
resume: null           # `swarmkit train resume=<run dir>` continues a run
run: null              # `swarmkit eval run=<run dir>` evaluates a run's policy
checkpoint: best       # which policy of the run: best, final, latest or the path of a .zip in it
policy: null           # `eval`/`record`: onnx (the run's exported file) or an exported <file.onnx>
episodes: 100          # episodes of `swarmkit eval` (and of `swarmkit record`, there default 1)
out: flight.rrd        # recording written by `swarmkit record`

hydra:
  run:
    dir: runs/${hydra.job.name}/${now:%Y-%m-%d_%H-%M-%S}
  sweep:
    dir: runs/${hydra.job.name}-multirun/${now:%Y-%m-%d_%H-%M-%S}
    subdir: ${hydra.job.num}
  job:
    chdir: false

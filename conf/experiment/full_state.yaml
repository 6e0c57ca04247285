# @package _global_
# Thesis section 5.1, full-state observations: 4 agents in the random columns world,
# the track picked with world.track=1..4.
defaults:
  - override /sensor: full_state
  - override /world: random_columns

# Each track's budget (agent-steps, over which the learning rate decays); a typed
# train.total_timesteps replaces it.
per_track:
  "1": {budget: 30000000}
  "2": {budget: 24000000}
  "3": {budget: 60000000}
  "4": {budget: 50000000}

train:
  total_timesteps: ${oc.select:'per_track.${world.track}.budget',20000000}

env:
  n_agents: 4

world:
  track: "1"

reward:
  obstacle_avoidance:
    variant: esdf        # eq. 4.7: ESDF distance
    weight: -0.3         # 3x conf/reward/default.yaml: more room around the columns
  separation:
    weight: -0.2         # 4x the default: agents keep apart where progress (eq. 4.5) pulls
                         # them all to the waypoint's centre. With both, tracks 1-4 reach
                         # 97/100/99/97% (84% on track 4 with the defaults), docs/results.md

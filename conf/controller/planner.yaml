# A privileged sampling planner (swarmkit/controllers/planner.py): reads the simulator's
# state, every waypoint and the world's obstacles; a reference and a teacher for imitation.
name: planner
cruise_speed: 1.5          # m/s, fastest candidate speed
headings: 24               # candidate directions in the horizontal plane
speeds: 3                  # candidate speeds per direction: cruise * k / speeds, k = 1..speeds (and hovering)
horizon: 1.5               # s, rollout length of each candidate
samples: 8                 # rollout points per candidate, evenly over the horizon
response_time: 0.35        # s, velocity time constant assumed in the rollouts and used for tracking
max_acceleration: 4.0      # m/s^2, bound on the commanded acceleration
climb_gain: 1.0            # 1/s, vertical speed per metre off the goal's height
max_climb: 0.5             # m/s, bound on that vertical speed
grid_spacing: 0.2          # m, cell of the cost-to-go fields (one per waypoint, Dijkstra)
clearance_spacing: 0.1     # m, cell of the 2-D clearance grid at the flight height
preferred_clearance: 0.6   # m, body-to-obstacle gap below which a path's metres cost more
narrow_cost: 2.0           # extra cost per metre at zero gap, linear to 0 at preferred_clearance
obstacle_margin: 0.6       # m, gap to obstacles and bounds penalised in the rollouts
agent_margin: 0.5          # m, gap beyond the contact distance of two agents penalised in the rollouts
obstacle_weight: 20.0      # cost per m^2 of obstacle margin intruded, per rollout sample
agent_weight: 20.0         # cost per m^2 of agent margin intruded, per rollout sample
effort_weight: 0.05        # cost per (m/s)^2 of velocity change
sequential: true           # agents plan in turn, predicting those before along their choice; false: all along current velocities
temperature: 0.3           # softmin over the candidates' costs (cost units); 0: fly the cheapest alone
goal_lead: 1.0             # m, a waypoint's field leads to its disk's diameter moved this far past its plane
goal_radius: 0.4           # m, the goal region's distance from that diameter
rim_margin: 0.2            # m, a rollout crossing a disk's plane nearer its rim than this counts as missing it
disk_inset: 0.5            # m, the diameter (and the crossing the field allows) stays this far inside the rim
hold_distance: 3.0         # m past the last waypoint where agents that are through wait
hold_radius: 1.5           # m, radius of the waiting region
field_obstacles: true      # false: the cost-to-go ignores the obstacles, only the rollouts (about horizon x cruise_speed ahead) meet them
yaw: hold                  # hold: keep each agent's yaw; velocity: turn it toward its own horizontal velocity
yaw_speed: 0.3             # m/s, speed below which "velocity" keeps the yaw

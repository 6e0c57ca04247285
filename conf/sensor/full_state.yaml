# Full-state observation with the nearest columns (thesis section 4.2.3); needs a columns world.
name: full_state
n_columns: 5               # count, m nearest columns observed as centre xy - p xy, world frame
neighbour_order: nearest   # nearest | index, order of the others' relative positions p_j - p
n_neighbours: null         # count, the nearest others observed (null: all); a fixed count keeps
                           # the observation's size for any swarm, missing ones a far point ahead
neighbour_velocity: false  # also observe v_j - v of the listed others (world frame, m/s), after their positions
pad_distance: 50.0         # m, a missing column is a point this far straight ahead
neighbour_noise_std: 0.0   # m, std of Gaussian noise on each p_j - p (0 = off)
waypoint_range: null       # m, the observed waypoint vector shortened to this length, direction kept (null: whole)
frame: world               # world | heading: every relative vector turned about the vertical with the body's yaw (heading: the same observation however the world is turned)

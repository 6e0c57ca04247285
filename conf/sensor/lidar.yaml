# 2D LiDAR cast through the world's ESDF, reduced to sector minima (thesis section 4.2.3).
name: lidar
n_rays: 60                 # count, rays per revolution, ray k at yaw + 2 pi k / n_rays
n_sectors: 6               # count, m partitions of the scan (n_rays must divide evenly)
max_range: 10.0            # m, range reported by a ray that hits nothing
hit_epsilon: 0.005         # m, field value below which a ray's hit is settled (secant, root-find or grazing steps)
surface_offset: 0.003      # m, ESDF level taken as the surface (centres interpolation bias)
max_steps: 96              # count, sphere-tracing steps per ray before giving up
full_scan: false           # true: every ray to its return (recordings, range noise); false: what the sectors need
tracer: auto               # auto | esdf | columns: exact ray-cylinder hits on column worlds (auto), else the ESDF trace
sector_obs: range          # range | point: each sector's closest return as its range d_j (thesis) or its x, y (world frame)
neighbour_order: nearest   # nearest | index, order of the others' relative positions p_j - p
n_neighbours: null         # count, the nearest others observed (null: all); a fixed count keeps
                           # the observation's size for any swarm, missing ones a far point ahead
neighbour_velocity: false  # also observe v_j - v of the listed others (world frame, m/s), after their positions
range_noise_std: 0.0       # m, std of Gaussian noise on each return (0 = off)
neighbour_noise_std: 0.0   # m, std of Gaussian noise on each p_j - p (0 = off)
waypoint_range: null       # m, the observed waypoint vector shortened to this length, direction kept (null: whole)
frame: world               # world | heading: every relative vector turned about the vertical with the body's yaw (heading: the same observation however the world is turned)

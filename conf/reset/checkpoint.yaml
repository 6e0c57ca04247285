name: checkpoint       # thesis section 4.2.5
p_save: 0.2            # probability of storing the swarm state when an agent passes a waypoint
p_reset: 0.5           # probability that a reset starts from a stored checkpoint
capacity: 8            # checkpoints kept per waypoint (and world, unless shared); the oldest is replaced
shared: false          # true: one buffer per waypoint for all worlds (same map and track), ~0 B per agent

name: checkpoint       # thesis section 4.2.5
p_save: 0.2            # probability of storing the swarm state when an agent passes a waypoint
p_reset: 0.5           # probability that a reset starts from a stored checkpoint
capacity: 256          # checkpoints kept per waypoint (and world, unless shared); the oldest is replaced
shared: true           # one pool per waypoint for all worlds (same map and track): a fixed ~190 KB
                       # a waypoint for 4 agents. false: one buffer per world, the thesis's layout
                       # (there with capacity 8), whose memory grows with the swarm

name: rewind
p_rewind: 0.5          # probability that a world whose swarm crashed restarts before the crash
back: 2.0              # s, the restart state is at least this long before the crash
every: 0.5             # s, how often each world's swarm state is kept
max_rewinds: 3         # restarts in a row from one crash before a fresh start at the track's start
ends: [obstacle, agent]  # the end reasons that rewind (obstacle, agent, bounds)

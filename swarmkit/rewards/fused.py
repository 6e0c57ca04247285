"""The built-in reward terms in one pass over the agents.

Nine terms computed one after another read the swarm's state nine times and launch nine
parallel loops; on a machine shared with other jobs each launch can wait for a
descheduled thread. When every configured term is one of ``swarmkit.rewards``, the
reward manager instead runs :func:`fused_rewards`, which calls the terms' own per-agent
functions (the ones their ``compute`` kernels call) in the configured order, weighs and
sums them. The values are bit-identical to the term-by-term path.
"""

from __future__ import annotations

import hashlib
import sys
from pathlib import Path

import numba as nb

from swarmkit.rewards.angular_velocity import angular_velocity_value
from swarmkit.rewards.base import FusedKind, deviation_value
from swarmkit.rewards.collide import collide_value
from swarmkit.rewards.obstacle_avoidance import esdf_value, lidar_value
from swarmkit.rewards.pass_goal import pass_goal_value
from swarmkit.rewards.progress import progress_value
from swarmkit.rewards.separation import separation_value
from swarmkit.rewards.velocity import velocity_value

_PROGRESS = FusedKind.PROGRESS
_COLLIDE = FusedKind.COLLIDE
_PASS_GOAL = FusedKind.PASS_GOAL
_OBSTACLE_ESDF = FusedKind.OBSTACLE_ESDF
_OBSTACLE_LIDAR = FusedKind.OBSTACLE_LIDAR
_SEPARATION = FusedKind.SEPARATION
_COHESION = FusedKind.COHESION
_VELOCITY = FusedKind.VELOCITY
_VELOCITY_ALIGNMENT = FusedKind.VELOCITY_ALIGNMENT
_ANGULAR_VELOCITY = FusedKind.ANGULAR_VELOCITY


@nb.njit(cache=True, parallel=True)
def fused_rewards(
    kinds,  # (T,) int64, FusedKind code of each term in the configured order
    params,  # (T, FusedKind.MAX_PARAMS) float64, each term's parameters
    weights,  # (T,) float64
    position,  # (W, A, 3)
    prev_position,  # (W, A, 3)
    velocity,  # (W, A, 3)
    omega,  # (W, A, 3)
    target,  # (W, A, 3)
    target_radius,  # (W, A)
    active,  # (W, A) bool
    passed,  # (W, A) bool
    pass_point,  # (W, A, 3)
    collided,  # (W, A) bool
    esdf,  # (W, A)
    sector_points,  # (W, A, m, 3) for the LiDAR variant of obstacle avoidance, else unused
    values,  # (T, W, A) out: each term's weighted value
    out,  # (W, A) out: their sum
):
    n_worlds, n_agents = out.shape
    for w in nb.prange(n_worlds):
        # The sums that cohesion and velocity alignment compare each agent against.
        p0 = p1 = p2 = v0 = v1 = v2 = 0.0
        for i in range(n_agents):
            p0 += position[w, i, 0]
            p1 += position[w, i, 1]
            p2 += position[w, i, 2]
            v0 += velocity[w, i, 0]
            v1 += velocity[w, i, 1]
            v2 += velocity[w, i, 2]
        inv = 1.0 / (n_agents - 1) if n_agents > 1 else 0.0
        for a in range(n_agents):
            total = 0.0
            for t in range(kinds.shape[0]):
                k = kinds[t]
                q = params[t]
                if k == _PROGRESS:
                    v = progress_value(prev_position, position, target, active, w, a)
                elif k == _COLLIDE:
                    v = collide_value(collided, q[0] != 0.0, w, a)
                elif k == _PASS_GOAL:
                    v = pass_goal_value(passed, active, pass_point, target, target_radius, w, a)
                elif k == _OBSTACLE_ESDF:
                    v = esdf_value(esdf, q[0], w, a)
                elif k == _OBSTACLE_LIDAR:
                    v = lidar_value(sector_points, velocity, w, a)
                elif k == _SEPARATION:
                    v = separation_value(position, q[0], q[1], q[2], w, a)
                elif k == _COHESION:
                    v = deviation_value(position, p0, p1, p2, inv, w, a) if n_agents > 1 else 0.0
                elif k == _VELOCITY:
                    v = velocity_value(velocity, q[0], q[1], q[2], q[3], q[4], w, a)
                elif k == _VELOCITY_ALIGNMENT:
                    v = deviation_value(velocity, v0, v1, v2, inv, w, a) if n_agents > 1 else 0.0
                elif k == _ANGULAR_VELOCITY:
                    v = angular_velocity_value(omega, w, a)
                else:  # not reached: the reward manager passes only the codes above
                    v = 0.0
                v *= weights[t]
                values[t, w, a] = v
                total += v
            out[w, a] = total


def _flush_if_sources_changed() -> None:
    """Drop the cached machine code of :func:`fused_rewards` when a file it inlines changed.

    Numba's cache only watches the file of the cached function itself, so an edited term
    would otherwise keep being scored by its old formula here. A digest of the term
    modules' sources is kept beside the cache; a different digest flushes it.
    """
    cache = getattr(fused_rewards, "_cache", None)
    if cache is None or not hasattr(cache, "flush"):
        return
    modules = sorted({fn.py_func.__module__ for fn in _INLINED})
    digest = hashlib.sha256()
    for name in modules:
        digest.update(Path(sys.modules[name].__file__).read_bytes())
    try:
        stamp = Path(cache.cache_path) / "fused_rewards.sources"
        if stamp.exists() and stamp.read_text() == digest.hexdigest():
            return
        cache.flush()
        stamp.write_text(digest.hexdigest())
    except OSError:  # an unwritable cache is not worth failing an import for
        pass


_INLINED = (
    angular_velocity_value,
    deviation_value,
    collide_value,
    esdf_value,
    lidar_value,
    pass_goal_value,
    progress_value,
    separation_value,
    velocity_value,
)
_flush_if_sources_changed()

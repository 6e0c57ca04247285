"""Episode rules as one Numba kernel: waypoint passing, collisions and termination.

Thesis section 3.2 and 4.1.1: an agent passes its next waypoint when the segment
between its consecutive positions crosses the waypoint's disk (eq. 3.3); a world ends
for all its agents when any agent touches an obstacle (ESDF below the agent radius),
another agent (eq. 4.1), the floor or the bounds, or when every agent has passed every
waypoint in order.
"""

from __future__ import annotations

import numba as nb
import numpy as np

from swarmkit.core.world import obstacle_distance, prefetch_ahead

# End reasons of a world's episode, shared with the env's infos and evaluation.
RUNNING = 0
SUCCESS = 1
OBSTACLE = 2
AGENT = 3
BOUNDS = 4
TIMEOUT = 5
END_REASONS = ("running", "success", "obstacle", "agent", "bounds", "timeout")


@nb.njit(cache=True, inline="always")
def _crosses_disk(p0, p1, centre, normal, radius, point_out):
    """eq. 3.3: does the segment p0 -> p1 pass through the disk? Writes the crossing point."""
    s0 = 0.0
    s1 = 0.0
    for d in range(3):
        s0 += (p0[d] - centre[d]) * normal[d]
        s1 += (p1[d] - centre[d]) * normal[d]
    # Either direction of crossing counts, as eq. 3.3 states it; touching the plane
    # from one side and leaving it does not count twice because the index advances.
    if s0 == s1 or (s0 > 0.0 and s1 > 0.0) or (s0 < 0.0 and s1 < 0.0):
        return False
    u = s0 / (s0 - s1)
    r2 = 0.0
    for d in range(3):
        x = p0[d] + u * (p1[d] - p0[d])
        point_out[d] = x
        r2 += (x - centre[d]) ** 2
    return r2 <= radius * radius


@nb.njit(cache=True, parallel=True)
def episode_kernel(
    state,  # (W, A, sd) after the dynamics step
    prev_position,  # (W, A, 3) before the step
    wp_position,  # (W, K, 3) each world's waypoints
    wp_normal,  # (W, K, 3)
    wp_radius,  # (W, K)
    n_waypoints,  # (W,) waypoints in use per world
    wp_index,  # (W, A) int64, next waypoint of each agent; updated in place
    layout,  # (W,) int64 each world's layout row
    packed,  # (L, 3, C) each layout's x, y, radius rows (WorldBatch.packed)
    zspan,  # (L, 2) the heights each layout's columns share, NaN: read from columns
    columns,  # (L, C, 5) each layout's columns, sorted by x where there are no grids
    max_radius,  # (L,) largest column radius of each layout, m
    grids,  # (L, nx, ny, nz) each layout's ESDF, or (0, 2, 2, 2) for exact columns
    grid_origin,
    grid_spacing,
    bounds_lo,  # (L, 3)
    bounds_hi,  # (L, 3)
    agent_radius,
    steps,  # (W,) int64 steps taken in the episode; updated in place
    max_steps,
    # outputs
    target,  # (W, A, 3) waypoint flown to at the start of the step
    target_radius,  # (W, A)
    active,  # (W, A) bool: had waypoints left at the start of the step
    passed,  # (W, A) bool
    pass_point,  # (W, A, 3)
    collided,  # (W, A) int8: 0 or the collision's end reason
    esdf,  # (W, A) signed distance of the agent's centre, m
    next_target,  # (W, A, 3) waypoint to fly to after the step
    reason,  # (W,) int8 end reason of the world (RUNNING while it goes on)
    min_distance,  # (W,) smallest distance between two agents, m
):
    n_worlds, n_agents = wp_index.shape
    for w in nb.prange(n_worlds):
        if grids.shape[0] == 0:  # exact distances from a layout per world
            prefetch_ahead(layout, packed, w)
        n_wp = n_waypoints[w]
        lo = bounds_lo[layout[w]]
        hi = bounds_hi[layout[w]]
        any_obstacle = False
        any_agent = False
        any_bounds = False
        all_done = True
        for a in range(n_agents):
            k = wp_index[w, a]
            kk = min(k, n_wp - 1)
            for d in range(3):
                target[w, a, d] = wp_position[w, kk, d]
            target_radius[w, a] = wp_radius[w, kk]
            active[w, a] = k < n_wp
            passed[w, a] = False
            if k < n_wp:
                if _crosses_disk(
                    prev_position[w, a],
                    state[w, a, 0:3],
                    wp_position[w, k],
                    wp_normal[w, k],
                    wp_radius[w, k],
                    pass_point[w, a],
                ):
                    passed[w, a] = True
                    wp_index[w, a] = k + 1
            if wp_index[w, a] < n_wp:
                all_done = False
            kn = min(wp_index[w, a], n_wp - 1)
            for d in range(3):
                next_target[w, a, d] = wp_position[w, kn, d]

            x = state[w, a, 0]
            y = state[w, a, 1]
            z = state[w, a, 2]
            dist = obstacle_distance(
                layout, packed, zspan, columns, max_radius, grids, grid_origin, grid_spacing,
                w, x, y, z,
            )
            esdf[w, a] = dist
            collided[w, a] = 0
            if dist < agent_radius:
                collided[w, a] = OBSTACLE
                any_obstacle = True
            elif not (
                # Written as "inside", so that a position that is not a number (a
                # diverged state) fails it and ends the episode instead of running on.
                x - agent_radius >= lo[0]
                and y - agent_radius >= lo[1]
                and z - agent_radius >= lo[2]
                and x + agent_radius <= hi[0]
                and y + agent_radius <= hi[1]
                and z + agent_radius <= hi[2]
            ):
                collided[w, a] = BOUNDS
                any_bounds = True

        closest = np.inf
        for a in range(n_agents):
            for b in range(a + 1, n_agents):
                d2 = 0.0
                for d in range(3):
                    d2 += (state[w, a, d] - state[w, b, d]) ** 2
                dist = np.sqrt(d2)
                if dist < closest:
                    closest = dist
                if dist < 2.0 * agent_radius:  # eq. 4.1
                    any_agent = True
                    if collided[w, a] == 0:
                        collided[w, a] = AGENT
                    if collided[w, b] == 0:
                        collided[w, b] = AGENT
        min_distance[w] = closest

        steps[w] += 1
        if any_obstacle:
            reason[w] = OBSTACLE
        elif any_agent:
            reason[w] = AGENT
        elif any_bounds:
            reason[w] = BOUNDS
        elif all_done:
            reason[w] = SUCCESS
        elif steps[w] >= max_steps:
            reason[w] = TIMEOUT
        else:
            reason[w] = RUNNING


@nb.njit(cache=True, parallel=True)
def targets_kernel(wp_position, wp_radius, n_waypoints, wp_index, worlds, target, target_radius):
    """The waypoint each agent of ``worlds`` flies to, from its waypoint index (after resets)."""
    n_agents = wp_index.shape[1]
    for j in nb.prange(worlds.shape[0]):
        w = worlds[j]
        n_wp = n_waypoints[w]
        for a in range(n_agents):
            k = min(wp_index[w, a], n_wp - 1)
            for d in range(3):
                target[w, a, d] = wp_position[w, k, d]
            target_radius[w, a] = wp_radius[w, k]

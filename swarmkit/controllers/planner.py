"""A privileged sampling planner: the swarm flown from the simulator's own state and maps.

Each control step, every agent rolls out a fan of candidate velocities (``headings``
directions times ``speeds`` speeds, and hovering) over ``horizon`` seconds with a
first-order response of time constant ``response_time``, and flies the softmin of
their costs (``temperature``; 0: the cheapest), a dynamic-window planner (Fox et al.
1997). A candidate's cost is

- the cost-to-go at its end: the length of the best path from there to the agent's
  goal, each metre weighted up where the gap to the obstacles is under
  ``preferred_clearance`` (Dijkstra on a ``grid_spacing`` grid of the world's bounds,
  one field per waypoint, built when an agent first needs it), so that a swarm threads
  the wide gaps between columns rather than the nearest ones, and never a dead end.
  A waypoint's goal is its disk's horizontal diameter (``disk_inset`` inside the rim)
  moved ``goal_lead`` past its plane, and the plane beside the disk is a wall: the
  agents spread over the disk and cross it inside, wherever they come from. Agents
  through their last waypoint wait in a region ``hold_distance`` past it;
- soft penalties where the rollout comes within ``obstacle_margin`` of an obstacle or the
  bounds, or within ``agent_margin`` of another agent's contact distance;
- a large cost for a rollout that touches either, the larger the sooner, and a half as
  large one for a rollout that crosses its waypoint's plane within ``rim_margin`` of
  the disk's rim or outside it.

The agents of a world plan one after another (``sequential``): those planned before are
predicted along the velocities they chose this step, the others along their current
ones. Obstacle gaps come from a 2-D clearance grid (``clearance_spacing``, bilinear) of
the world's obstacles at its flight height, rasterized column by column for column
worlds and read from the world's distances (its ESDF) otherwise, once for fixed maps and
at each episode start for maps drawn per world.

Each agent keeps its yaw (``yaw="hold"``) or is turned toward its own velocity
(``yaw="velocity"``).

It reads the state of every agent, the obstacles and every agent's waypoint, informed
or not: it sees more than any agent's sensors, a reference and a teacher for
imitation (``train.imitation.teacher=planner``), not an onboard swarm method.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numba as nb
import numpy as np

from swarmkit.controllers._geometry import EpisodeWatch, to_action
from swarmkit.core.controller import Controller
from swarmkit.core.dynamics import yaw_of
from swarmkit.core.errors import require
from swarmkit.core.registry import CONTROLLERS
from swarmkit.core.world import obstacle_distance

if TYPE_CHECKING:
    from swarmkit.core.env import SwarmVecEnv

# Traversal cost per metre of a cell whose gap to the obstacles is below the body's
# radius (the agent cannot be there): high but finite, so that every cell has a value
# and the field stays smooth where the bilinear lookup mixes in such cells.
BLOCKED_COST = 50.0
# Cost of a rollout that touches an obstacle, the bounds or an agent at its first
# sample; later contacts cost proportionally less.
CONTACT_COST = 1000.0
# Cost of a rollout that crosses its waypoint's plane outside the disk (the waypoint
# missed, and a turn back through the others ahead), likewise per remaining sample.
MISS_COST = 500.0
# Largest obstacle gap (m) the clearance grid of a column world holds: the rules compare
# gaps only with margins well below it.
CLEARANCE_CAP = 2.0
# What the planner steers each agent's yaw to (Params.yaw).
YAW_MODES = ("hold", "velocity")


@CONTROLLERS.register("planner")
class PlannerController(Controller):
    """Sampled velocities scored by a clearance-weighted cost-to-go and rollout contacts."""

    stateless = True  # plans from the env's state at each call; its grids are caches

    @dataclass
    class Params:
        cruise_speed: float = 1.5  # m/s, fastest candidate speed
        headings: int = 24  # candidate directions in the horizontal plane
        speeds: int = 3  # candidate speeds per direction, cruise * k / speeds, k = 1..speeds
        horizon: float = 1.5  # s, rollout length of each candidate
        samples: int = 8  # rollout points per candidate, evenly over the horizon
        response_time: float = 0.35  # s, velocity time constant of rollouts and of tracking
        max_acceleration: float = 4.0  # m/s^2, bound on the commanded acceleration
        climb_gain: float = 1.0  # 1/s, vertical speed per metre off the goal's height
        max_climb: float = 0.5  # m/s, bound on that vertical speed
        grid_spacing: float = 0.2  # m, cell of the cost-to-go fields
        clearance_spacing: float = 0.1  # m, cell of the clearance grid
        preferred_clearance: float = 0.6  # m, gap below which a path's metres cost more
        narrow_cost: float = 2.0  # extra cost per metre at zero gap (linear to 0 at preferred)
        obstacle_margin: float = 0.6  # m, gap to obstacles and bounds penalised in rollouts
        agent_margin: float = 0.5  # m, gap to other agents' contact distance penalised
        obstacle_weight: float = 20.0  # cost per m^2 of obstacle margin intruded, per sample
        agent_weight: float = 20.0  # cost per m^2 of agent margin intruded, per sample
        effort_weight: float = 0.05  # cost per (m/s)^2 of velocity change
        temperature: float = 0.3  # softmin over the candidates' costs; 0: the cheapest alone
        # true: the agents of a world plan in turn, each predicting those before it along
        # the velocity they chose; false: every agent predicts every other along its
        # current velocity, as the neighbours' observed velocities tell
        sequential: bool = True
        goal_lead: float = 1.0  # m, a field leads to the disk's diameter moved this far past it
        goal_radius: float = 0.4  # m, the goal region's distance from that diameter
        disk_inset: float = 0.5  # m, the field's crossing of a disk stays this far inside its rim
        rim_margin: float = 0.2  # m, rollouts crossing a disk's plane nearer its rim miss it
        hold_distance: float = 3.0  # m, past the last waypoint, where finished agents wait
        hold_radius: float = 1.5  # m, radius of that waiting region
        # false: the cost-to-go fields ignore the obstacles (the shortest path to the
        # goal, around its waypoint's plane), and only the rollouts meet them, within
        # about horizon x cruise_speed: a teacher that decides from what lies near, as
        # an agent's LiDAR sees it, rather than from the whole map
        field_obstacles: bool = True
        # The heading each agent is steered to: "hold" keeps its yaw, "velocity" turns
        # it toward its own horizontal velocity (its yaw kept while that is under
        # yaw_speed), so that its body and heading frames look where it flies. The
        # velocity is what the agent observes, so its yaw rate is learnable from that.
        yaw: str = "hold"
        yaw_speed: float = 0.3  # m/s, speed under which "velocity" holds the yaw

        def __post_init__(self) -> None:
            require(self.yaw in YAW_MODES, "yaw", self.yaw, f"expected one of {YAW_MODES}")
            for name in (
                "cruise_speed",
                "horizon",
                "response_time",
                "max_acceleration",
                "max_climb",
                "grid_spacing",
                "clearance_spacing",
                "preferred_clearance",
                "goal_radius",
                "hold_radius",
                "yaw_speed",
            ):
                value = getattr(self, name)
                require(value > 0, name, value, "must be positive")
            for name in (
                "climb_gain",
                "narrow_cost",
                "obstacle_margin",
                "agent_margin",
                "obstacle_weight",
                "agent_weight",
                "effort_weight",
                "temperature",
                "goal_lead",
                "disk_inset",
                "rim_margin",
                "hold_distance",
            ):
                value = getattr(self, name)
                require(value >= 0, name, value, "must be >= 0")
            for name in ("headings", "speeds", "samples"):
                value = getattr(self, name)
                require(int(value) == value and value >= 1, name, value, "must be an integer >= 1")
            require(self.headings >= 4, "headings", self.headings, "must be >= 4")

    def __init__(self, params: Params, env: SwarmVecEnv) -> None:
        super().__init__(params, env)
        p = params
        batch = env.worlds
        W, A = env.n_worlds, env.n_agents
        self.radius = float(env.params.agent_radius)
        span = batch.bounds_hi[:, :2] - batch.bounds_lo[:, :2]
        # One clearance grid per layout row and one field per world and slot, each as
        # large as the largest row's bounds.
        cx, cy = (int(math.ceil(float(s) / p.clearance_spacing)) + 1 for s in span.max(axis=0))
        fx, fy = (int(math.ceil(float(s) / p.grid_spacing)) + 1 for s in span.max(axis=0))
        L = batch.bounds_lo.shape[0]
        self.clearance = np.zeros((L, cx, cy), dtype=np.float32)
        # What the cost-to-go fields route around: the clearance itself, or the bounds'
        # walls alone.
        self.field_clearance = self.clearance
        if not p.field_obstacles:
            self.field_clearance = np.zeros_like(self.clearance)
            for g in range(L):
                _fill_walls(
                    self.field_clearance, g, batch.bounds_lo[g], batch.bounds_hi[g],
                    p.clearance_spacing, CLEARANCE_CAP,
                )  # fmt: skip
        # Distinct goals in one world at once: at most one per agent, and one per
        # waypoint plus the hold region.
        slots = min(A, batch.wp_position.shape[1] + 1)
        self.fields = np.zeros((W, slots, fx, fy), dtype=np.float32)
        self.slot_key = np.full((W, slots), -1, dtype=np.int64)
        self.chosen = np.zeros((W, A, 3))
        self._acc = np.zeros((W, A, 3))
        self._per_world = bool(batch.per_world)
        self._episodes = EpisodeWatch(env)
        self._built = False  # the clearance grid of every layout, at the first call
        k = np.arange(1, p.speeds + 1) / p.speeds
        angles = 2.0 * np.pi * np.arange(p.headings) / p.headings
        fan = (
            p.cruise_speed
            * k[None, :, None]
            * np.stack([np.cos(angles), np.sin(angles)], -1)[:, None, :]
        )
        self.candidates = np.concatenate([np.zeros((1, 2)), fan.reshape(-1, 2)])  # (C, 2) m/s

    def _build_clearance(self, rows: np.ndarray) -> None:
        """Rebuild the clearance grid of layout ``rows``, at each row's flight height."""
        batch = self.env.worlds
        if len(rows) == 0:
            return
        # The flight height of a row: its first world's first waypoint's (the mean of
        # all worlds' for a row no world flies yet, as in a mesh bank).
        first_world = np.full(batch.bounds_lo.shape[0], -1, dtype=np.int64)
        first_world[batch.layout[::-1]] = np.arange(len(batch.layout))[::-1]
        rows = np.asarray(rows, dtype=np.int64)
        z = np.where(
            first_world[rows] >= 0,
            batch.wp_position[np.maximum(first_world[rows], 0), 0, 2],
            batch.wp_position[:, 0, 2].mean(),
        )
        if batch.exact:
            # Columns: each one's distance written into the cells near it, the rest
            # capped; the same values where a rule reads them (gaps up to its margins).
            _column_clearance_kernel(
                batch.columns, batch.n_columns, rows, z, batch.bounds_lo, batch.bounds_hi,
                self.params.clearance_spacing, CLEARANCE_CAP, self.clearance,
            )  # fmt: skip
            return
        _clearance_kernel(
            np.arange(batch.bounds_lo.shape[0], dtype=np.int64), batch.packed, batch.zspan,
            batch.columns, batch.max_radius, batch.grids, batch.grid_origin,
            batch.grid_spacing, rows, z, batch.bounds_lo, batch.bounds_hi,
            self.params.clearance_spacing, self.clearance,
        )  # fmt: skip

    def act(self, obs: np.ndarray) -> np.ndarray:
        env, p = self.env, self.params
        batch = env.worlds
        new = self._episodes.new()  # every world at the first call
        if new.any() and (self._per_world or not self._built):
            self._build_clearance(np.unique(batch.layout[new]))
            self._built = True
        state = env.state
        _plan_kernel(
            state, env.wp_index, batch.n_waypoints, batch.wp_position, batch.wp_normal,
            batch.wp_radius, batch.layout, batch.bounds_lo, batch.bounds_hi, new, self.clearance,
            self.field_clearance, p.clearance_spacing, self.fields, p.grid_spacing,
            self.slot_key, self.candidates, self.radius, p.horizon, p.samples,
            p.response_time, p.max_acceleration,
            p.climb_gain, p.max_climb, p.preferred_clearance, p.narrow_cost,
            p.obstacle_margin, p.agent_margin, p.obstacle_weight, p.agent_weight,
            p.effort_weight, p.temperature, p.sequential, p.goal_lead, p.goal_radius,
            p.disk_inset, p.rim_margin, p.hold_distance, p.hold_radius,
            self.chosen, self._acc,
        )  # fmt: skip
        q = state[..., 6:10]
        yaw = yaw_of(q[..., 0], q[..., 1], q[..., 2], q[..., 3])
        if p.yaw == "velocity":
            vx, vy = state[..., 3], state[..., 4]
            yaw = np.where(np.hypot(vx, vy) >= p.yaw_speed, np.arctan2(vy, vx), yaw)
        return to_action(env, self._acc, yaw)


@nb.njit(cache=True, parallel=True)
def _clearance_kernel(
    layout, packed, zspan, columns, max_radius, grids, origin, spacing,
    rows, heights, bounds_lo, bounds_hi, h, out,
):  # fmt: skip
    """Obstacle distance (m) at the nodes of each row's grid, at the row's flight height;
    the bounds' walls count as obstacles. ``layout`` maps each row to itself."""
    nx, ny = out.shape[1], out.shape[2]
    for j in nb.prange(rows.shape[0]):
        g, z = rows[j], heights[j]
        lo, hi = bounds_lo[g], bounds_hi[g]
        _fill_walls(out, g, lo, hi, h, np.inf)
        for i in range(nx):
            x = lo[0] + i * h
            for k in range(ny):
                y = lo[1] + k * h
                d = obstacle_distance(
                    layout, packed, zspan, columns, max_radius, grids, origin, spacing,
                    g, x, y, z,
                )  # fmt: skip
                out[g, i, k] = min(out[g, i, k], d)


@nb.njit(cache=True, inline="always")
def _fill_walls(out, g, lo, hi, h, cap):
    """Row ``g`` of ``out``: each node's distance to the bounds' side walls, at most ``cap``."""
    for i in range(out.shape[1]):
        x = lo[0] + i * h
        for k in range(out.shape[2]):
            y = lo[1] + k * h
            out[g, i, k] = min(cap, x - lo[0], hi[0] - x, y - lo[1], hi[1] - y)


@nb.njit(cache=True, parallel=True)
def _column_clearance_kernel(columns, n_columns, rows, heights, bounds_lo, bounds_hi, h, cap, out):
    """:func:`_clearance_kernel` for layouts of vertical columns, capped at ``cap`` m:
    each column's distance is written only into the cells within ``cap`` of it."""
    nx, ny = out.shape[1], out.shape[2]
    for j in nb.prange(rows.shape[0]):
        g, z = rows[j], heights[j]
        lo, hi = bounds_lo[g], bounds_hi[g]
        _fill_walls(out, g, lo, hi, h, cap)
        for m in range(n_columns[g]):
            cx, cy, r = columns[g, m, 0], columns[g, m, 1], columns[g, m, 2]
            below = max(columns[g, m, 3] - z, z - columns[g, m, 4], 0.0)  # height outside
            reach = r + cap
            i0 = max(int(math.floor((cx - reach - lo[0]) / h)), 0)
            i1 = min(int(math.ceil((cx + reach - lo[0]) / h)), nx - 1)
            k0 = max(int(math.floor((cy - reach - lo[1]) / h)), 0)
            k1 = min(int(math.ceil((cy + reach - lo[1]) / h)), ny - 1)
            for i in range(i0, i1 + 1):
                dx = lo[0] + i * h - cx
                for k in range(k0, k1 + 1):
                    dy = lo[1] + k * h - cy
                    side = math.sqrt(dx * dx + dy * dy) - r
                    if below > 0.0:
                        d = math.sqrt(max(side, 0.0) ** 2 + below * below)
                    else:
                        d = side
                    if d < out[g, i, k]:
                        out[g, i, k] = d


@nb.njit(cache=True, inline="always")
def _bilinear(grid, x0, y0, h, x, y):
    """Bilinear value of ``grid`` (nx, ny), node (0, 0) at (x0, y0), spacing ``h``; points
    outside are read at the nearest edge."""
    nx, ny = grid.shape
    u = min(max((x - x0) / h, 0.0), nx - 1.000001)
    v = min(max((y - y0) / h, 0.0), ny - 1.000001)
    i, k = int(u), int(v)
    fu, fv = u - i, v - k
    return (1.0 - fu) * ((1.0 - fv) * grid[i, k] + fv * grid[i, k + 1]) + fu * (
        (1.0 - fv) * grid[i + 1, k] + fv * grid[i + 1, k + 1]
    )


@nb.njit(cache=True)
def _heap_push(keys, items, size, key, item):
    i = size
    keys[i], items[i] = key, item
    while i > 0:
        parent = (i - 1) // 2
        if keys[parent] <= keys[i]:
            break
        keys[parent], keys[i] = keys[i], keys[parent]
        items[parent], items[i] = items[i], items[parent]
        i = parent
    return size + 1


@nb.njit(cache=True)
def _heap_pop(keys, items, size):
    key, item = keys[0], items[0]
    size -= 1
    keys[0], items[0] = keys[size], items[size]
    i = 0
    while True:
        left, smallest = 2 * i + 1, i
        if left < size and keys[left] < keys[smallest]:
            smallest = left
        if left + 1 < size and keys[left + 1] < keys[smallest]:
            smallest = left + 1
        if smallest == i:
            break
        keys[smallest], keys[i] = keys[i], keys[smallest]
        items[smallest], items[i] = items[i], items[smallest]
        i = smallest
    return key, item, size


@nb.njit(cache=True)
def cost_to_go(
    clearance, ch, x0, y0, x1, y1, h, gx, gy, tx, ty, half, goal_r, wx, wy, wall_half,
    radius, pref, narrow, out,
):  # fmt: skip
    """Dijkstra's cost-to-go (m, clearance-weighted) over the ``h`` grid of the box
    (x0, y0)-(x1, y1) into ``out`` (its first nodes), from the goal: the points within
    ``goal_r`` of the segment (gx, gy) +- u (tx, ty), |u| <= ``half`` ((tx, ty) a unit
    vector; ``half`` 0: a disk).

    Each metre through a node costs 1 + ``narrow`` * (1 - gap / ``pref``) where the gap
    between body and obstacle is under ``pref``, and ``BLOCKED_COST`` where there is
    none. With ``wall_half`` > 0 a waypoint's plane through (wx, wy), along (tx, ty),
    costs ``BLOCKED_COST`` too (one node each side) farther than ``wall_half`` from
    (wx, wy): paths toward the goal cross it within the disk. Nodes beyond the box keep
    the value of its edge.
    """
    nx = min(int(math.ceil((x1 - x0) / h)) + 1, out.shape[0])
    ny = min(int(math.ceil((y1 - y0) / h)) + 1, out.shape[1])
    n = nx * ny
    weight = np.empty(n)
    value = np.full(n, np.inf)
    done = np.zeros(n, dtype=np.bool_)
    keys = np.empty(8 * n + 8)
    items = np.empty(8 * n + 8, dtype=np.int64)
    size = 0
    for i in range(nx):
        x = x0 + i * h
        for k in range(ny):
            y = y0 + k * h
            gap = _bilinear(clearance, x0, y0, ch, x, y) - radius
            if gap <= 0.0:
                c = BLOCKED_COST
            elif gap < pref:
                c = 1.0 + narrow * (1.0 - gap / pref)
            else:
                c = 1.0
            if wall_half > 0.0:
                along = (x - wx) * tx + (y - wy) * ty
                across = (x - wx) * ty - (y - wy) * tx
                if abs(across) <= h and abs(along) > wall_half:
                    c = BLOCKED_COST
            weight[i * ny + k] = c
            u = min(max((x - gx) * tx + (y - gy) * ty, -half), half)
            if (x - gx - u * tx) ** 2 + (y - gy - u * ty) ** 2 <= goal_r * goal_r:
                value[i * ny + k] = 0.0
                size = _heap_push(keys, items, size, 0.0, i * ny + k)
    if size == 0:  # a goal disk between nodes: start from its nearest node
        i = min(max(int(round((gx - x0) / h)), 0), nx - 1)
        k = min(max(int(round((gy - y0) / h)), 0), ny - 1)
        value[i * ny + k] = 0.0
        size = _heap_push(keys, items, size, 0.0, i * ny + k)
    diag = math.sqrt(2.0) * h
    while size > 0:
        d, node, size = _heap_pop(keys, items, size)
        if done[node]:
            continue
        done[node] = True
        i, k = node // ny, node % ny
        for di in range(-1, 2):
            for dk in range(-1, 2):
                if di == 0 and dk == 0:
                    continue
                ii, kk = i + di, k + dk
                if ii < 0 or ii >= nx or kk < 0 or kk >= ny:
                    continue
                m = ii * ny + kk
                if done[m]:
                    continue
                step = diag if di != 0 and dk != 0 else h
                nd = d + step * 0.5 * (weight[node] + weight[m])
                if nd < value[m]:
                    value[m] = nd
                    size = _heap_push(keys, items, size, nd, m)
    for i in range(out.shape[0]):
        for k in range(out.shape[1]):
            out[i, k] = value[min(i, nx - 1) * ny + min(k, ny - 1)]


@nb.njit(cache=True, parallel=True)
def _plan_kernel(
    state, wp_index, n_waypoints, wp_position, wp_normal, wp_radius, layout, bounds_lo,
    bounds_hi, new, clearance, field_clearance, ch, fields, h, slot_key, candidates, radius,
    horizon, samples, tau, a_max, climb_gain, max_climb, pref, narrow, obs_margin,
    agent_margin, w_obs, w_agent,
    w_effort, temperature, sequential, lead, goal_r, inset, rim_margin, hold, hold_r, chosen, acc,
):  # fmt: skip
    n_worlds, n_agents = wp_index.shape
    n_slots = slot_key.shape[1]
    n_cand = candidates.shape[0]
    contact = 2.0 * radius
    # Sample times and the lag term of the first-order response, tau (1 - e^(-t / tau)).
    times = np.empty(samples)
    lags = np.empty(samples)
    for k in range(samples):
        times[k] = horizon * (k + 1) / samples
        lags[k] = tau * (1.0 - math.exp(-times[k] / tau))
    for w in nb.prange(n_worlds):
        others = np.empty((samples, n_agents, 3))
        ez_k = np.empty(samples)
        g = layout[w]
        lo, hi = bounds_lo[g], bounds_hi[g]
        n_wp = n_waypoints[w]
        if new[w]:
            for s in range(n_slots):
                slot_key[w, s] = -1
        slot_of = np.empty(n_agents, dtype=np.int64)
        costs = np.empty(n_cand)
        best_c = 0
        keys = np.empty(n_agents, dtype=np.int64)
        for a in range(n_agents):
            keys[a] = min(wp_index[w, a], n_wp)  # n_wp: done, wait past the last disk
        for a in range(n_agents):
            key = keys[a]
            slot = -1
            for s in range(n_slots):
                if slot_key[w, s] == key:
                    slot = s
            if slot < 0:  # a slot no agent of this world needs now
                for s in range(n_slots):
                    used = False
                    for b in range(n_agents):
                        if slot_key[w, s] == keys[b]:
                            used = True
                    if not used:
                        slot = s
                        break
                j = min(key, n_wp - 1)
                c, nrm = wp_position[w, j], wp_normal[w, j]
                # The disk's horizontal diameter, when its normal is mostly horizontal.
                nh = math.sqrt(nrm[0] ** 2 + nrm[1] ** 2)
                tx, ty = (-nrm[1] / nh, nrm[0] / nh) if nh > 0.5 else (1.0, 0.0)
                half = max(wp_radius[w, j] - inset, 0.0) if nh > 0.5 else 0.0
                if key < n_wp:  # the disk's diameter, inset, moved lead past its plane
                    gx, gy, gr = c[0] + lead * nrm[0], c[1] + lead * nrm[1], goal_r
                    wall = half
                else:  # the waiting region past the last disk
                    gx = min(max(c[0] + hold * nrm[0], lo[0] + hold_r), hi[0] - hold_r)
                    gy = min(max(c[1] + hold * nrm[1], lo[1] + hold_r), hi[1] - hold_r)
                    gr, half, wall = hold_r, 0.0, 0.0
                cost_to_go(
                    field_clearance[g], ch, lo[0], lo[1], hi[0], hi[1], h, gx, gy, tx, ty, half,
                    gr, c[0], c[1], wall, radius, pref, narrow, fields[w, slot],
                )  # fmt: skip
                slot_key[w, slot] = key
            slot_of[a] = slot
        clr = clearance[g]
        for a in range(n_agents):
            key = keys[a]
            j = min(key, n_wp - 1)
            c, nrm = wp_position[w, j], wp_normal[w, j]
            px, py, pz = state[w, a, 0], state[w, a, 1], state[w, a, 2]
            vx, vy, vz = state[w, a, 3], state[w, a, 4], state[w, a, 5]
            vc_z = min(max(climb_gain * (c[2] - pz), -max_climb), max_climb)
            # An agent that went past its waypoint's plane beside the disk flies back to
            # the near side, since the field's goal lies past the plane.
            behind = -1.0
            if key < n_wp:
                behind = (px - c[0]) * nrm[0] + (py - c[1]) * nrm[1] + (pz - c[2]) * nrm[2]
            rim = wp_radius[w, j] - rim_margin
            # The others at every sample: those planned already along the velocity they
            # chose, the rest along their current one; and this agent's own height.
            for k in range(samples):
                t, r = times[k], lags[k]
                ez_k[k] = pz + vc_z * t + (vz - vc_z) * r
                for b in range(n_agents):
                    if b < a and sequential:
                        for d in range(3):
                            u = chosen[w, b, d]
                            others[k, b, d] = state[w, b, d] + u * t + (state[w, b, 3 + d] - u) * r
                    else:
                        for d in range(3):
                            others[k, b, d] = state[w, b, d] + state[w, b, 3 + d] * t
            field = fields[w, slot_of[a]]
            best = np.inf
            for ci in range(n_cand):
                cx, cy = candidates[ci, 0], candidates[ci, 1]
                cost = w_effort * ((cx - vx) ** 2 + (cy - vy) ** 2 + (vc_z - vz) ** 2)
                hit = -1
                ex, ey, ez, side = px, py, pz, behind
                for k in range(samples):
                    t, r = times[k], lags[k]
                    fx, fy, fz = ex, ey, ez
                    ex = px + cx * t + (vx - cx) * r
                    ey = py + cy * t + (vy - cy) * r
                    ez = ez_k[k]
                    if side < 0.0:  # crossing the waypoint's plane beside its disk misses it
                        was = side
                        side = (ex - c[0]) * nrm[0] + (ey - c[1]) * nrm[1] + (ez - c[2]) * nrm[2]
                        if side >= 0.0:
                            u = was / (was - side)
                            mx = fx + u * (ex - fx) - c[0]
                            my = fy + u * (ey - fy) - c[1]
                            mz = fz + u * (ez - fz) - c[2]
                            if mx * mx + my * my + mz * mz > rim * rim:
                                cost += MISS_COST * (samples - k)
                    gap = _bilinear(clr, lo[0], lo[1], ch, ex, ey) - radius
                    gap = min(gap, ez - lo[2] - radius, hi[2] - ez - radius)
                    if gap < obs_margin:
                        cost += w_obs * (obs_margin - gap) ** 2 / samples
                    if gap < 0.0 and hit < 0:
                        hit = k
                    for b in range(n_agents):
                        if b == a:
                            continue
                        dx = ex - others[k, b, 0]
                        dy = ey - others[k, b, 1]
                        dz = ez - others[k, b, 2]
                        gap_b = math.sqrt(dx * dx + dy * dy + dz * dz) - contact
                        if gap_b < agent_margin:
                            cost += w_agent * (agent_margin - gap_b) ** 2 / samples
                        if gap_b < 0.0 and hit < 0:
                            hit = k
                if behind > 0.0:
                    bx, by = c[0] - lead * nrm[0], c[1] - lead * nrm[1]
                    cost += math.sqrt((ex - bx) ** 2 + (ey - by) ** 2)
                else:
                    cost += _bilinear(field, lo[0], lo[1], h, ex, ey)
                if hit >= 0:
                    cost += CONTACT_COST * (samples - hit)
                costs[ci] = cost
                if cost < best:
                    best, best_c = cost, ci
            if temperature > 0.0:  # softmin: the candidates near the best, blended
                ux, uy, total = 0.0, 0.0, 0.0
                for ci in range(n_cand):
                    weight = math.exp(-(costs[ci] - best) / temperature)
                    ux += weight * candidates[ci, 0]
                    uy += weight * candidates[ci, 1]
                    total += weight
                ux, uy = ux / total, uy / total
            else:
                ux, uy = candidates[best_c, 0], candidates[best_c, 1]
            chosen[w, a, 0], chosen[w, a, 1], chosen[w, a, 2] = ux, uy, vc_z
            ax, ay, az = (ux - vx) / tau, (uy - vy) / tau, (vc_z - vz) / tau
            norm = math.sqrt(ax * ax + ay * ay + az * az)
            scale = min(1.0, a_max / max(norm, 1e-12))
            acc[w, a, 0], acc[w, a, 1], acc[w, a, 2] = ax * scale, ay * scale, az * scale

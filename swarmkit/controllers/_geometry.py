"""What an agent knows onboard, shared by the swarm controllers (boids, pacnav).

Decodes an observation through its sensor's ``layout`` into the vectors a swarm rule
needs, keeps each agent's odometry and the tracks and path histories of its neighbours
from consecutive observations, and aims informed agents through their waypoint. Only the
observation, the LiDAR's per-sector closest points (the same scan as the observed sector
minima) and the control step are read; the env's state only by the vehicle's own
geometric layer in ``to_action``.
"""

from __future__ import annotations

from typing import Any, NamedTuple

import numba as nb
import numpy as np

from swarmkit.core.errors import ConfigError


class Perception(NamedTuple):
    """One step of onboard information, batched ``(n_worlds, n_agents, ...)``, world frame."""

    velocity: np.ndarray  # (W, A, 3) own velocity, m/s
    yaw: np.ndarray  # (W, A) own heading, rad
    waypoint: np.ndarray  # (W, A, 3) next waypoint minus own position, m; zeros when uninformed
    informed: np.ndarray  # (W, A) bool, whether the waypoint is observed
    # (W, A, N, 3) p_j - p of the N observed others, m, in the sensor's order: N is the
    # sensor's k_neighbours, or A - 1 where it lists more than there are others.
    neighbours: np.ndarray
    obstacles: np.ndarray  # (W, A, m, 3) closest obstacle points relative to the agent, m
    obstacle_valid: np.ndarray  # (W, A, m) bool, whether each point is a return


class Onboard:
    """Reads observations of the env's sensor as an agent would, with no privileged state.

    LiDAR observations give one range per sector; the bearing of that return is taken from
    the sensor's ``sector_points``, which the scan behind this observation filled, else
    (when their shape does not match) the sector's central ray stands in for it; with
    ``sector_obs: point`` the observation holds the points themselves.
    ``full_state`` observations give the centres of the nearest columns, turned into their
    closest surface points with an assumed ``column_radius``; their absolute position is
    never read. A sensor with neither block gives no obstacles.
    """

    def __init__(self, env: Any, column_radius: float) -> None:
        self.env = env
        self.sensor = env.sensor
        self.layout = self.sensor.layout
        frame = getattr(self.sensor.params, "frame", "world")
        if frame != "world":
            raise ConfigError(
                f"controller: sensor.frame={frame}; the swarm controllers read world-frame "
                "observations (their yaw from the rotation block): use sensor.frame=world"
            )
        self.n_worlds, self.n_agents = env.n_worlds, env.n_agents
        self.column_radius = float(column_radius)
        for block in ("velocity", "rotation", "neighbours"):
            if block not in self.layout:
                raise ConfigError(
                    f"controller: sensor {type(self.sensor).__name__} has no {block!r} block; "
                    "swarm controllers need velocity, rotation and neighbours in the observation"
                )
        block = self.layout["neighbours"]
        listed = (block.stop - block.start) // 3  # sensor.n_neighbours, or A - 1 by default
        # Slots past the other agents hold the sensor's far stand-in point, not an agent.
        self.n_neighbours = min(listed, self.n_agents - 1)
        self._listed = listed

    def perceive(self, obs: np.ndarray) -> Perception:
        W, A = self.n_worlds, self.n_agents
        o = np.asarray(obs, dtype=np.float64).reshape(W, A, -1)
        lay = self.layout
        velocity = o[..., lay["velocity"]]
        rot = o[..., lay["rotation"]]
        yaw = np.arctan2(rot[..., 3], rot[..., 0])  # R is row-major: R10, R00
        if "waypoint" in lay:
            waypoint = o[..., lay["waypoint"]]
        else:
            waypoint = np.zeros((W, A, 3))
        # Uninformed agents read exact zeros (sensor contract); an informed agent is never
        # exactly on the waypoint's centre since it aims past it.
        informed = np.any(waypoint != 0.0, axis=-1)
        neighbours = o[..., lay["neighbours"]].reshape(W, A, self._listed, 3)
        neighbours = neighbours[:, :, : self.n_neighbours]
        if "sectors" in lay:
            points, valid = self._lidar_points(o[..., lay["sectors"]], yaw)
        elif "sector_points" in lay:
            points, valid = self._lidar_xy(o[..., lay["sector_points"]])
        elif "columns" in lay:
            points, valid = self._column_points(o[..., lay["columns"]])
        else:
            points, valid = np.zeros((W, A, 0, 3)), np.zeros((W, A, 0), dtype=bool)
        return Perception(velocity, yaw, waypoint, informed, neighbours, points, valid)

    def _lidar_points(self, ranges: np.ndarray, yaw: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        W, A, m = ranges.shape
        p = self.sensor.params
        n_rays = int(getattr(p, "n_rays", m))
        per = max(n_rays // m, 1)
        # The central ray of each sector, for when the scan's own points are not at hand.
        centre = 2.0 * np.pi * (np.arange(m) * per + 0.5 * (per - 1)) / n_rays
        heading = yaw[..., None] + centre
        direction = np.stack([np.cos(heading), np.sin(heading), np.zeros_like(heading)], -1)
        scan = getattr(self.sensor, "sector_points", None)
        if scan is not None and scan.shape == (W, A, m, 3):
            norm = np.linalg.norm(scan[..., :2], axis=-1, keepdims=True)
            direction = np.where(norm > 1e-9, scan / np.maximum(norm, 1e-12), direction)
        max_range = float(getattr(p, "max_range", np.inf))
        valid = ranges < max_range - 1e-6
        return ranges[..., None] * direction, valid

    def _lidar_xy(self, xy: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        W, A = xy.shape[:2]
        xy = xy.reshape(W, A, -1, 2)
        points = np.concatenate([xy, np.zeros((W, A, xy.shape[2], 1))], axis=-1)
        max_range = float(getattr(self.sensor.params, "max_range", np.inf))
        valid = np.linalg.norm(xy, axis=-1) < max_range - 1e-6
        return points, valid

    def _column_points(self, cols: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        W, A = cols.shape[:2]
        xy = cols.reshape(W, A, -1, 2)
        dist = np.linalg.norm(xy, axis=-1, keepdims=True)
        # The closest point of a vertical column's surface, at the agent's height.
        surface = xy * (1.0 - self.column_radius / np.maximum(dist, 1e-9))
        surface = np.where(dist > self.column_radius, surface, 0.0)
        points = np.concatenate([surface, np.zeros((W, A, xy.shape[2], 1))], axis=-1)
        return points, np.ones((W, A, xy.shape[2]), dtype=bool)


class EpisodeWatch:
    """Which worlds began a new episode since the controller last looked.

    The env's episode counter is bookkeeping (a clock), not sensing: a controller's
    memory of the previous episode must not leak into the next one. Read through the
    counter, not the step number, a controller that is asked for actions only every few
    steps still sees each world's new episode once.
    """

    def __init__(self, env: Any) -> None:
        self.env = env
        self.seen: np.ndarray | None = None

    def new(self) -> np.ndarray:
        """(W,) bool: worlds whose episode has changed since the last call (all at the first)."""
        count = np.asarray(self.env.episode_count)
        new = np.ones(len(count), dtype=bool) if self.seen is None else count != self.seen
        self.seen = count.copy()
        return new


def to_action(env: Any, acceleration: np.ndarray, yaw: np.ndarray) -> np.ndarray:
    """The vehicle's own geometric layer: desired acceleration and heading -> action."""
    n = env.num_envs
    action = env.dynamics.acceleration_to_action(
        env.state.reshape(n, -1), acceleration.reshape(n, 3), yaw.reshape(n)
    )
    return np.asarray(action, dtype=np.float32)


def clip_norm(v: np.ndarray, limit: float) -> np.ndarray:
    norm = np.linalg.norm(v, axis=-1, keepdims=True)
    return v * np.minimum(1.0, limit / np.maximum(norm, 1e-12))


class WaypointAim:
    """Where an informed agent flies: ``lead`` metres past its waypoint along its approach.

    Aiming past the disk makes the agent cross it at speed. The approach direction is
    frozen within ``freeze`` metres of the waypoint and once the waypoint is behind, so
    after the last waypoint (which stays in the observation) the agent holds its point
    ``lead`` past it instead of turning back. A new waypoint is recognised by its jump in
    the agent's odometry frame.
    """

    def __init__(self, n_worlds: int, n_agents: int, lead: float, freeze: float = 2.0) -> None:
        self.lead, self.freeze = float(lead), float(freeze)
        self.approach = np.zeros((n_worlds, n_agents, 3))
        self.anchor = np.full((n_worlds, n_agents, 3), np.nan)

    def update(self, seen: Perception, odometry: np.ndarray, new: np.ndarray) -> np.ndarray:
        wp = seen.waypoint
        at = odometry + wp  # the waypoint in the agent's odometry frame
        self.approach[new] = 0.0
        self.anchor[new] = np.nan
        moved = ~(np.linalg.norm(at - self.anchor, axis=-1) < 0.5)  # NaN anchor: moved
        dist = np.linalg.norm(wp, axis=-1)
        ahead = np.einsum("wad,wad->wa", wp, self.approach) > 0.0
        unset = ~np.any(self.approach != 0.0, axis=-1)
        turn = seen.informed & (dist > 1e-9) & (moved | unset | (ahead & (dist > self.freeze)))
        self.approach[turn] = wp[turn] / dist[turn, None]
        self.anchor[:] = at
        return np.where(seen.informed[..., None], wp + self.lead * self.approach, 0.0)


class NeighbourTracks:
    """Each agent's odometry and the tracks of its neighbours, from observations alone.

    Odometry integrates the agent's own observed velocity (trapezoidal rule over the
    control step); a neighbour's position in that frame is odometry plus its observed
    relative position. Observations list neighbours nearest first, so identities are
    kept by matching each track's predicted position to the nearest measurement
    (greedy, closest pair first). Per track: the current relative position, a smoothed
    velocity and a path history sampled every ``interval`` steps, oldest first.

    ``n_neighbours`` is how many others the observation lists (``Onboard.n_neighbours``;
    default all others). With fewer than the others (``sensor.n_neighbours``), the set
    of the nearest changes as agents move: a track then goes on with the agent that took
    its place, as it would for a robot that sees only its nearest neighbours.
    """

    def __init__(
        self,
        n_worlds: int,
        n_agents: int,
        dt: float,
        velocity_time_constant: float,
        interval: int,
        length: int,
        n_neighbours: int | None = None,
    ) -> None:
        W, A = n_worlds, n_agents
        N = max(n_agents - 1, 0) if n_neighbours is None else int(n_neighbours)
        self.dt = float(dt)
        self.alpha = min(1.0, self.dt / max(float(velocity_time_constant), 1e-9))
        self.interval = max(int(interval), 1)
        self.odometry = np.zeros((W, A, 3))
        self.prev_velocity = np.zeros((W, A, 3))
        self.position = np.zeros((W, A, N, 3))  # odometry frame, m
        self.relative = np.zeros((W, A, N, 3))  # p_k - p now, world frame, m
        self.velocity = np.zeros((W, A, N, 3))  # world frame, m/s
        self.history = np.zeros((W, A, N, max(int(length), 1), 3))  # odometry frame, m
        self.count = np.zeros((W, A), dtype=np.int64)  # samples held in the history
        self.clock = np.zeros((W, A), dtype=np.int64)  # steps since the episode started

    def update(self, seen: Perception, new: np.ndarray) -> None:
        _track_kernel(
            np.ascontiguousarray(seen.neighbours),
            np.ascontiguousarray(seen.velocity),
            np.ascontiguousarray(new, dtype=np.bool_),
            self.dt,
            self.alpha,
            self.interval,
            self.odometry,
            self.prev_velocity,
            self.position,
            self.relative,
            self.velocity,
            self.history,
            self.count,
            self.clock,
        )


@nb.njit(cache=True, parallel=True)
def _track_kernel(
    measured,
    velocity,
    new,
    dt,
    alpha,
    interval,
    odometry,
    prev_velocity,
    position,
    relative,
    track_velocity,
    history,
    count,
    clock,
):
    n_worlds, n_agents, n_tracks = measured.shape[0], measured.shape[1], measured.shape[2]
    length = history.shape[3]
    for w in nb.prange(n_worlds):
        used = np.zeros(n_tracks, dtype=np.bool_)
        match = np.empty(n_tracks, dtype=np.int64)
        for a in range(n_agents):
            if new[w]:
                clock[w, a] = 0
                count[w, a] = 0
                for d in range(3):
                    odometry[w, a, d] = 0.0
                    prev_velocity[w, a, d] = velocity[w, a, d]
                for k in range(n_tracks):
                    for d in range(3):
                        position[w, a, k, d] = measured[w, a, k, d]
                        relative[w, a, k, d] = measured[w, a, k, d]
                        # Everyone starts together; the own velocity is the best first guess.
                        track_velocity[w, a, k, d] = velocity[w, a, d]
            else:
                clock[w, a] += 1
                for d in range(3):
                    odometry[w, a, d] += 0.5 * (prev_velocity[w, a, d] + velocity[w, a, d]) * dt
                    prev_velocity[w, a, d] = velocity[w, a, d]
                for k in range(n_tracks):
                    used[k] = False
                    match[k] = -1
                for _ in range(n_tracks):
                    best, bk, bm = np.inf, -1, -1
                    for k in range(n_tracks):
                        if match[k] >= 0:
                            continue
                        for m in range(n_tracks):
                            if used[m]:
                                continue
                            c = 0.0
                            for d in range(3):
                                pred = position[w, a, k, d] + track_velocity[w, a, k, d] * dt
                                e = odometry[w, a, d] + measured[w, a, m, d] - pred
                                c += e * e
                            if c < best:
                                best, bk, bm = c, k, m
                    match[bk] = bm
                    used[bm] = True
                for k in range(n_tracks):
                    m = match[k]
                    for d in range(3):
                        now = odometry[w, a, d] + measured[w, a, m, d]
                        raw = (now - position[w, a, k, d]) / dt
                        track_velocity[w, a, k, d] += alpha * (raw - track_velocity[w, a, k, d])
                        position[w, a, k, d] = now
                        relative[w, a, k, d] = measured[w, a, m, d]
            if clock[w, a] % interval == 0:
                slot = count[w, a]
                if slot < length:
                    count[w, a] = slot + 1
                else:
                    slot = length - 1
                    for k in range(n_tracks):
                        for s in range(length - 1):
                            for d in range(3):
                                history[w, a, k, s, d] = history[w, a, k, s + 1, d]
                for k in range(n_tracks):
                    for d in range(3):
                        history[w, a, k, slot, d] = position[w, a, k, d]

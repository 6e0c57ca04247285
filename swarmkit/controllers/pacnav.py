"""PACNav-style collective navigation with no communication and no absolute position.

After Ahmad et al. 2022 (Persistence Administered Collective Navigation, Bioinspiration
& Biomimetics; thesis sections 2.1 and 5.2). Informed agents fly to the goal, here their
next waypoint; uninformed agents choose a neighbour to follow from the recorded paths of
the others (path persistence and path similarity); obstacles and neighbours closer than
R_0 are immediate threats that a reactive avoidance rule steers around. Each agent uses
only its own velocity, the relative positions of the others and its own LiDAR.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

import numba as nb
import numpy as np

from swarmkit.controllers._geometry import (
    EpisodeWatch,
    NeighbourTracks,
    Onboard,
    Perception,
    WaypointAim,
    clip_norm,
    to_action,
)
from swarmkit.core.controller import Controller
from swarmkit.core.errors import ParamError, require
from swarmkit.core.registry import CONTROLLERS

if TYPE_CHECKING:
    from swarmkit.core.env import SwarmVecEnv

NO_TARGET = -1  # an uninformed agent that has not chosen a neighbour yet holds its place
GOAL = -2  # an informed agent's target is its waypoint


@CONTROLLERS.register("pacnav")
class PacnavController(Controller):
    """Target selection by path persistence and similarity, then motion to the target.

    ``target`` (W, A) holds each agent's choice: ``GOAL``, ``NO_TARGET`` or the index of
    one of its neighbour tracks (``tracks.relative[w, a, target]`` is where it is).
    """

    @dataclass
    class Params:
        max_speed: float = 1.0  # m/s, bound on the desired velocity (PACNav's vel_max)
        navigation_gain: float = 1.2  # 1/s, desired velocity per metre toward the target, k_nav
        velocity_gain: float = 3.0  # 1/s, acceleration per m/s of desired velocity error
        max_acceleration: float = 4.0  # m/s^2, bound on the commanded acceleration
        lead_distance: float = 6.0  # m, informed agents aim this far past the waypoint
        threat_radius: float = 2.5  # m, R_0: closer obstacles and agents are immediate threats
        follow_radius: float = 4.0  # m, R_f: only neighbours farther than this become targets
        avoidance_gain: float = 1.0  # m^1.5/s, threat speed per 1/sqrt(d) - 1/sqrt(d_max)
        safety_radius: float = 0.6  # m, own radius plus margin, taken off every range
        approach_exponent: float = 8.0  # -, slow-down (d / R_f)^this toward close neighbours
        wait_distance: float = 10.0  # m, mean neighbour gap at which informed agents would stop
        wait_floor: float = 0.3  # -, least speed fraction an informed agent keeps while waiting
        history_interval: float = 0.2  # s, time between recorded points of a neighbour's path
        history_length: int = 20  # count, points kept per path (20 x 0.2 s = 4 s)
        min_history: int = 3  # count, points a path needs before its neighbour can be chosen
        min_step: float = 0.01  # m, shorter displacements have no direction (cosine 0)
        follow_path: bool = True  # follow the target's recorded path, not a beeline to it
        lookahead: float = 1.0  # m, how far along the target's path the follower aims
        column_radius: float = 0.25  # m, radius assumed for a full_state sensor's columns

        def __post_init__(self) -> None:
            for name in (
                "max_speed",
                "navigation_gain",
                "velocity_gain",
                "max_acceleration",
                "follow_radius",
                "approach_exponent",
                "wait_distance",
                "history_interval",
                "min_step",
                "lookahead",
            ):
                value = getattr(self, name)
                require(value > 0, name, value, "must be positive")
            for name in ("lead_distance", "avoidance_gain", "safety_radius", "column_radius"):
                value = getattr(self, name)
                require(value >= 0, name, value, "must be >= 0")
            require(
                self.threat_radius > self.safety_radius,
                "threat_radius",
                self.threat_radius,
                f"must exceed safety_radius={self.safety_radius} (m)",
            )
            require(0 <= self.wait_floor <= 1, "wait_floor", self.wait_floor, "must lie in [0, 1]")
            require(
                3 <= self.min_history <= self.history_length,
                "min_history",
                self.min_history,
                f"must lie in [3, history_length={self.history_length}]: path persistence "
                "compares two consecutive displacements",
            )

    def __init__(self, params: Params, env: SwarmVecEnv) -> None:
        super().__init__(params, env)
        W, A = env.n_worlds, env.n_agents
        dt = env.params.dt
        interval = round(params.history_interval / dt)
        if interval < 1:
            raise ParamError(
                "history_interval", params.history_interval, f"must be >= the control step {dt} s"
            )
        self.onboard = Onboard(env, params.column_radius)
        # Positions are recorded every step; the velocity estimate is not used by PACNav.
        n = self.onboard.n_neighbours
        self.tracks = NeighbourTracks(W, A, dt, 1.0, interval, params.history_length, n)
        self.aim = WaypointAim(W, A, params.lead_distance)
        self.target = np.full((W, A), NO_TARGET, dtype=np.int64)
        self.desired_velocity = np.zeros((W, A, 3))
        self.score = np.zeros((W, A, n))
        self._episodes = EpisodeWatch(env)

    def plan(self, obs: np.ndarray) -> np.ndarray:
        """Advance the onboard memory by one observation; the desired velocities (W, A, 3)."""
        self._update(obs)
        return self.desired_velocity.copy()

    def act(self, obs: np.ndarray) -> np.ndarray:
        p = self.params
        seen = self._update(obs)
        # PACNav commands velocities; the flight controller's velocity loop is this one.
        acc = p.velocity_gain * (self.desired_velocity - seen.velocity)
        return to_action(self.env, clip_norm(acc, p.max_acceleration), seen.yaw)

    def _update(self, obs: np.ndarray) -> Perception:
        p = self.params
        seen = self.onboard.perceive(obs)
        new = self._episodes.new()
        self.target[new] = NO_TARGET
        self.desired_velocity[new] = 0.0
        self.tracks.update(seen, new)
        aim = self.aim.update(seen, self.tracks.odometry, new)
        t = self.tracks
        _pacnav_kernel(
            np.ascontiguousarray(seen.informed),
            np.ascontiguousarray(aim),
            t.odometry,
            t.relative,
            t.position,
            t.history,
            t.count,
            np.ascontiguousarray(seen.obstacles),
            np.ascontiguousarray(seen.obstacle_valid),
            p.max_speed,
            p.navigation_gain,
            p.threat_radius,
            p.follow_radius,
            p.avoidance_gain,
            p.safety_radius,
            p.approach_exponent,
            p.wait_distance,
            p.wait_floor,
            p.min_history,
            p.min_step,
            p.follow_path,
            p.lookahead,
            self.target,
            self.score,
            self.desired_velocity,
        )
        return seen


# -- path analysis ----------------------------------------------------------------------


@nb.njit(cache=True, inline="always")
def _step_cosine(a0, a1, b0, b1, min_step):
    """Cosine between displacements a1 - a0 and b1 - b0; 0 when either is too short."""
    na, nb_, dot = 0.0, 0.0, 0.0
    for d in range(3):
        da = a1[d] - a0[d]
        db = b1[d] - b0[d]
        na += da * da
        nb_ += db * db
        dot += da * db
    if na < min_step * min_step or nb_ < min_step * min_step:
        return 0.0
    return dot / np.sqrt(na * nb_)


@nb.njit(cache=True)
def path_persistence(path: np.ndarray, n: int, min_step: float) -> float:
    """How steadily a path keeps its direction: the mean cosine between consecutive
    displacements of its first ``n`` points (``path`` (H, 3), oldest first), in [-1, 1];
    -1 below 3 points. A straight path gives 1, right-angle zig-zags 0, reversals -1.
    """
    if n < 3:
        return -1.0
    s = 0.0
    for k in range(n - 2):
        s += _step_cosine(path[k], path[k + 1], path[k + 1], path[k + 2], min_step)
    return s / (n - 2)


@nb.njit(cache=True)
def path_similarity(a: np.ndarray, b: np.ndarray, n: int, min_step: float) -> float:
    """How alike two paths recorded at the same times move: the mean cosine between their
    simultaneous displacements over the first ``n`` points, in [-1, 1]; -1 below 2 points.
    """
    if n < 2:
        return -1.0
    s = 0.0
    for k in range(n - 1):
        s += _step_cosine(a[k], a[k + 1], b[k], b[k + 1], min_step)
    return s / (n - 1)


@nb.njit(cache=True, inline="always")
def _threat(px, py, safety, d_max, gain, cx, cy):
    """Avoidance velocity (x, y) for one immediate threat at (px, py) relative to the agent.

    The speed ``gain (1/sqrt(d) - 1/sqrt(d_max))`` grows as the gap ``d`` to the threat
    closes. Its direction is the one straight away from the threat turned by
    ``(pi / 2) d / d_max`` toward the side of the agent's current desired velocity
    (cx, cy): sideways, sliding around the threat, where it is still far, and straight
    away at contact. With no velocity to compare, straight away.
    """
    dist = np.sqrt(px * px + py * py)
    if dist < 1e-9:
        return 0.0, 0.0
    gap = max(dist - safety, 0.01)
    if gap >= d_max:
        return 0.0, 0.0
    speed = gain * (1.0 / np.sqrt(gap) - 1.0 / np.sqrt(d_max))
    ax, ay = -px / dist, -py / dist
    c_norm = np.sqrt(cx * cx + cy * cy)
    if c_norm < 0.017:  # sqrt(3) cm/s: no meaningful motion to keep
        return speed * ax, speed * ay
    angle = 0.5 * np.pi * gap / d_max
    ca, sa = np.cos(angle), np.sin(angle)
    lx, ly = ca * ax - sa * ay, sa * ax + ca * ay  # turned left
    rx, ry = ca * ax + sa * ay, -sa * ax + ca * ay  # turned right
    if lx * cx + ly * cy >= rx * cx + ry * cy:
        return speed * lx, speed * ly
    return speed * rx, speed * ry


@nb.njit(cache=True, parallel=True)
def _pacnav_kernel(
    informed,
    aim,
    odometry,
    rel,
    position,
    history,
    count,
    obstacles,
    valid,
    v_max,
    k_nav,
    r_threat,
    r_follow,
    k_avoid,
    safety,
    exponent,
    wait,
    floor,
    min_history,
    min_step,
    follow_path,
    lookahead,
    target,
    score,
    v_des,
):
    n_worlds, n_agents = informed.shape[0], informed.shape[1]
    n_nb = rel.shape[2]
    n_obs = obstacles.shape[2]
    d_max = r_threat - safety
    for w in nb.prange(n_worlds):
        nav = np.zeros(3)
        for a in range(n_agents):
            n_hist = count[w, a]
            # Path persistence (principle 1) plus the similarity to every other observed
            # path (principle 2): a steady neighbour moving with a group is a likely leader.
            for j in range(n_nb):
                s = path_persistence(history[w, a, j], n_hist, min_step)
                for k in range(n_nb):
                    if k != j:
                        s += path_similarity(history[w, a, j], history[w, a, k], n_hist, min_step)
                score[w, a, j] = s
            if informed[w, a]:
                target[w, a] = GOAL
                for d in range(3):
                    nav[d] = aim[w, a, d]
                # Informed agents slow down while the group is spread out, so that they
                # do not leave the uninformed ones behind.
                if n_nb > 0:
                    gap = 0.0
                    for k in range(n_nb):
                        r = rel[w, a, k]
                        gap += max(np.sqrt(r[0] * r[0] + r[1] * r[1] + r[2] * r[2]) - safety, 0.01)
                    gap /= n_nb
                    slow = max(floor, 1.0 - (gap / wait) ** 2)
                    for d in range(3):
                        nav[d] *= slow
            else:
                if target[w, a] == GOAL:
                    target[w, a] = NO_TARGET
                cur = target[w, a]
                best = cur
                best_score = score[w, a, cur] if cur >= 0 else -np.inf
                for c in range(n_nb):
                    if c == cur or n_hist < min_history:
                        continue
                    r = rel[w, a, c]
                    if np.sqrt(r[0] * r[0] + r[1] * r[1] + r[2] * r[2]) <= r_follow:
                        continue  # close neighbours are collision avoidance's business
                    if cur >= 0:
                        # A candidate closing in on the current target is following it:
                        # choosing it would only lead back to the same place.
                        d_then, d_now = 0.0, 0.0
                        for d in range(3):
                            t_now = position[w, a, cur, d]
                            d_then += (history[w, a, c, 0, d] - t_now) ** 2
                            d_now += (position[w, a, c, d] - t_now) ** 2
                        if d_now < d_then:
                            continue
                    if score[w, a, c] > best_score:
                        best, best_score = c, score[w, a, c]
                target[w, a] = best
                for d in range(3):
                    nav[d] = rel[w, a, best, d] if best >= 0 else 0.0
                if best >= 0 and follow_path and n_hist > 0:
                    # The target's own recent path is free of obstacles and went through
                    # the waypoints it passed: pursue it from its point nearest to us,
                    # ``lookahead`` further on, instead of cutting across to the target.
                    near, near_d = 0, np.inf
                    for s in range(n_hist):
                        e = 0.0
                        for d in range(3):
                            e += (history[w, a, best, s, d] - odometry[w, a, d]) ** 2
                        if e < near_d:
                            near, near_d = s, e
                    for s in range(near, n_hist):
                        e = 0.0
                        for d in range(3):
                            e += (history[w, a, best, s, d] - odometry[w, a, d]) ** 2
                        if e > lookahead * lookahead:
                            for d in range(3):
                                nav[d] = history[w, a, best, s, d] - odometry[w, a, d]
                            break
                # Approaching neighbours inside R_f is slowed in their direction only, so
                # the follower settles behind its target instead of running into it. In
                # the horizontal plane, as PACNav's motion: in 3D, slowing toward two
                # neighbours would leave a vertical remainder that makes the agent climb.
                for k in range(n_nb):
                    rx, ry = rel[w, a, k, 0], rel[w, a, k, 1]
                    dist = np.sqrt(rx * rx + ry * ry)
                    if dist < 1e-9:
                        continue
                    proj = (nav[0] * rx + nav[1] * ry) / dist
                    gap = max(dist - safety, 0.01)
                    if proj > 0.0 and gap < r_follow:
                        keep = (gap / r_follow) ** exponent
                        nav[0] -= (1.0 - keep) * proj * rx / dist
                        nav[1] -= (1.0 - keep) * proj * ry / dist
            vx, vy, vz = k_nav * nav[0], k_nav * nav[1], k_nav * nav[2]
            speed = np.sqrt(vx * vx + vy * vy + vz * vz)
            if speed > v_max:
                vx, vy, vz = vx * v_max / speed, vy * v_max / speed, vz * v_max / speed
            # Immediate threats, in the LiDAR's plane: the mean avoidance over the obstacles
            # and the mean over the agents, so that a crowd of returns from one trunk does
            # not outweigh the navigation.
            cx, cy = v_des[w, a, 0], v_des[w, a, 1]
            sx, sy, ns = 0.0, 0.0, 0
            for j in range(n_obs):
                if valid[w, a, j]:
                    fx, fy = _threat(
                        obstacles[w, a, j, 0], obstacles[w, a, j, 1], safety, d_max, k_avoid, cx, cy
                    )
                    if fx != 0.0 or fy != 0.0:
                        sx, sy, ns = sx + fx, sy + fy, ns + 1
            ax, ay, na = 0.0, 0.0, 0
            for k in range(n_nb):
                fx, fy = _threat(rel[w, a, k, 0], rel[w, a, k, 1], safety, d_max, k_avoid, cx, cy)
                if fx != 0.0 or fy != 0.0:
                    ax, ay, na = ax + fx, ay + fy, na + 1
            if ns > 0:
                vx, vy = vx + sx / ns, vy + sy / ns
            if na > 0:
                vx, vy = vx + ax / na, vy + ay / na
            speed = np.sqrt(vx * vx + vy * vy + vz * vz)
            if speed > v_max:
                vx, vy, vz = vx * v_max / speed, vy * v_max / speed, vz * v_max / speed
            v_des[w, a, 0], v_des[w, a, 1], v_des[w, a, 2] = vx, vy, vz

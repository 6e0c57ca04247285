"""A plain waypoint-following controller that proves the environment flyable.

Each agent aims at its own point of its next waypoint's disk (its start-formation
offset, scaled into the disk, pushed ``lead_distance`` past the disk's plane so that it
crosses at speed) so the swarm does not converge on the centre; the position
error gives a desired velocity capped at the cruise speed, the velocity error a desired
acceleration, and nearby neighbours add a repulsion. The dynamics plugin's geometric
layer turns that acceleration into collective thrust and body rates. Agents that have
passed their last waypoint hold their own point just past it until the others are through.

It reads the env's state directly: it is a reference for testing, not a swarm method
restricted to onboard sensing.
"""

from __future__ import annotations

from dataclasses import dataclass

import numba as nb
import numpy as np

from swarmkit.core.controller import Controller
from swarmkit.core.errors import require
from swarmkit.core.registry import CONTROLLERS


@nb.njit(cache=True, parallel=True)
def _desired_acceleration(
    state,
    wp_position,  # (W, K, 3)
    wp_normal,  # (W, K, 3)
    n_waypoints,  # (W,)
    wp_index,
    aim_offset,  # (W, K, A, 3)
    lead,
    cruise,
    kp,
    kv,
    a_max,
    sep_d,
    sep_k,
    out,
):
    n_worlds, n_agents = wp_index.shape
    for w in nb.prange(n_worlds):
        n_wp = n_waypoints[w]
        for a in range(n_agents):
            k = wp_index[w, a]
            if k < n_wp:
                # Aim past the disk so the agent crosses its plane at speed; an agent that
                # went past the plane outside the disk aims back across it.
                rel = wp_position[w, k] + aim_offset[w, k, a] - state[w, a, 0:3]
                side = 1.0 if np.dot(rel, wp_normal[w, k]) >= 0.0 else -1.0
                err = rel + side * lead * wp_normal[w, k]
            else:
                # Done: hold the agent's own point past the last disk, clear of the others.
                j = n_wp - 1
                err = (
                    wp_position[w, j]
                    + aim_offset[w, j, a]
                    + 2.0 * lead * wp_normal[w, j]
                    - state[w, a, 0:3]
                )
            v_des = kp * err
            speed = np.sqrt(np.sum(v_des**2))
            if speed > cruise:
                v_des *= cruise / speed
            acc = kv * (v_des - state[w, a, 3:6])
            for b in range(n_agents):
                if b == a:
                    continue
                d = state[w, a, 0:3] - state[w, b, 0:3]
                dist = np.sqrt(np.sum(d**2))
                if 1e-9 < dist < sep_d:
                    acc += sep_k * (sep_d - dist) * d / dist
            norm = np.sqrt(np.sum(acc**2))
            if norm > a_max:
                acc *= a_max / norm
            out[w, a] = acc


@CONTROLLERS.register("waypoint")
class WaypointController(Controller):
    @dataclass
    class Params:
        cruise_speed: float = 1.2  # speed toward the waypoint, m/s
        position_gain: float = 1.0  # desired velocity per metre of position error, 1/s
        velocity_gain: float = 3.0  # desired acceleration per m/s of velocity error, 1/s
        max_acceleration: float = 4.0  # bound on the commanded acceleration, m/s^2
        offset_fraction: float = 0.5  # aim point offset as a fraction of the waypoint radius
        lead_distance: float = 1.0  # aim this far past the waypoint's plane, m
        separation_distance: float = 1.2  # neighbours closer than this push away, m
        separation_gain: float = 2.0  # repulsive acceleration per metre inside that distance, m/s^2

        def __post_init__(self) -> None:
            for name in ("cruise_speed", "position_gain", "velocity_gain", "max_acceleration"):
                value = getattr(self, name)
                require(value > 0, name, value, "must be positive")
            require(
                0 <= self.offset_fraction < 1,
                "offset_fraction",
                self.offset_fraction,
                "must lie in [0, 1)",
            )
            require(
                self.separation_distance >= 0,
                "separation_distance",
                self.separation_distance,
                "must be >= 0 (m)",
            )
            require(
                self.separation_gain >= 0, "separation_gain", self.separation_gain, "must be >= 0"
            )

    def __init__(self, params: Params, env) -> None:
        super().__init__(params, env)
        self._acc = np.zeros((env.n_worlds, env.n_agents, 3))

    def _aim_offsets(self) -> np.ndarray:
        """(W, K, A, 3): each agent's own point in each waypoint's disk, per world.

        The start formation is laid into the disk: its left-right offsets stay lateral
        and its front-back offsets become up-down, so agents one behind the other at the
        start still aim at distinct points. The pattern is scaled to fit the disk.
        """
        b = self.env.worlds
        offsets = b.starts - b.start_centre[:, None]
        cy, sy = np.cos(b.start_yaw)[:, None], np.sin(b.start_yaw)[:, None]
        forward = offsets[..., 0] * cy + offsets[..., 1] * sy + offsets[..., 2]
        left = -offsets[..., 0] * sy + offsets[..., 1] * cy
        normals = b.wp_normal
        lateral = np.cross(np.array([0.0, 0.0, 1.0]), normals)
        norm = np.linalg.norm(lateral, axis=-1, keepdims=True)
        # A vertical waypoint normal has no preferred lateral axis: take world y.
        lateral = np.where(norm > 1e-9, lateral / np.maximum(norm, 1e-12), [0.0, 1.0, 0.0])
        up = np.cross(normals, lateral)
        aim = (
            left[:, None, :, None] * lateral[:, :, None, :]
            + forward[:, None, :, None] * up[:, :, None, :]
        )
        spread = np.linalg.norm(aim, axis=-1).max(axis=2, keepdims=True)
        limit = self.params.offset_fraction * b.wp_radius[..., None]
        scale = np.where(spread > limit, limit / np.maximum(spread, 1e-12), 1.0)
        return np.ascontiguousarray(aim * scale[..., None])

    def act(self, obs: np.ndarray | None = None) -> np.ndarray:
        env, p = self.env, self.params
        # Every world's own track, which resets may have drawn anew.
        _desired_acceleration(
            env.state,
            env.wp_position,
            env.wp_normal,
            env.n_waypoints,
            env.wp_index,
            self._aim_offsets(),
            p.lead_distance,
            p.cruise_speed,
            p.position_gain,
            p.velocity_gain,
            p.max_acceleration,
            p.separation_distance,
            p.separation_gain,
            self._acc,
        )
        n = env.num_envs
        yaw = np.repeat(env.worlds.start_yaw, env.n_agents)
        action = env.dynamics.acceleration_to_action(
            env.state.reshape(n, -1), self._acc.reshape(n, 3), yaw
        )
        return np.asarray(action, dtype=np.float32)

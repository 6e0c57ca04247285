"""Reynolds's boids flying the swarm tracks from onboard observations only.

The three rules of the Boids model (thesis section 4.2.4, Fig. 4.5; Reynolds 1987) --
separation, cohesion and velocity alignment -- plus attraction to the next waypoint for
informed agents and avoidance of the obstacles the LiDAR sees, summed into one bounded
desired acceleration that the vehicle's geometric layer turns into thrust and body rates.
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
from swarmkit.core.errors import require
from swarmkit.core.registry import CONTROLLERS

if TYPE_CHECKING:
    from swarmkit.core.env import SwarmVecEnv

# Order of the rule terms in ``BoidsController.rules``.
RULES = ("separation", "cohesion", "alignment", "goal", "obstacles")


@CONTROLLERS.register("boids")
class BoidsController(Controller):
    """Separation, cohesion, alignment, waypoint attraction and obstacle avoidance.

    Neighbour velocities, which the observation does not contain, are estimated from the
    change of their relative positions between steps (``NeighbourTracks``).
    """

    @dataclass
    class Params:
        cruise_speed: float = 1.2  # m/s, speed of informed agents toward their aim point
        position_gain: float = 1.0  # 1/s, desired speed per metre to the aim point
        goal_gain: float = 2.0  # 1/s, acceleration per m/s of error to that desired velocity
        lead_distance: float = 2.0  # m, aim this far past the waypoint; hold there after the last
        separation_distance: float = 1.5  # m, d_psi_s of eq. 4.11: closer neighbours push away
        contact_distance: float = 0.6  # m, c of eq. 4.11: where the push reaches separation_gain
        separation_gain: float = 6.0  # m/s^2, push from one neighbour at contact_distance
        cohesion_gain: float = 1.5  # 1/s^2, acceleration per metre toward the others' centre
        alignment_gain: float = 3.0  # 1/s, acceleration per m/s off the others' mean velocity
        velocity_time_constant: float = 0.2  # s, smoothing of the neighbour velocity estimates
        obstacle_distance: float = 1.5  # m, obstacle surface distance where avoidance starts
        obstacle_gain: float = 1.0  # m^2/s^2, radial push per (1/d - 1/obstacle_distance), d in m
        steer_gain: float = 2.0  # m^2/s^2, sideways steer-to-avoid per (1/d - 1/obstacle_distance)
        body_radius: float = 0.3  # m, the vehicle's own radius, subtracted from obstacle ranges
        column_radius: float = 0.25  # m, radius assumed for the columns a full_state sensor lists
        max_acceleration: float = 4.0  # m/s^2, bound on the summed desired acceleration

        def __post_init__(self) -> None:
            for name in (
                "cruise_speed",
                "position_gain",
                "goal_gain",
                "separation_distance",
                "velocity_time_constant",
                "obstacle_distance",
                "max_acceleration",
            ):
                value = getattr(self, name)
                require(value > 0, name, value, "must be positive")
            for name in (
                "lead_distance",
                "separation_gain",
                "cohesion_gain",
                "alignment_gain",
                "obstacle_gain",
                "steer_gain",
                "body_radius",
                "column_radius",
            ):
                value = getattr(self, name)
                require(value >= 0, name, value, "must be >= 0")
            require(
                0 <= self.contact_distance < self.separation_distance,
                "contact_distance",
                self.contact_distance,
                f"must lie in [0, separation_distance={self.separation_distance}) (m)",
            )

    def __init__(self, params: Params, env: SwarmVecEnv) -> None:
        super().__init__(params, env)
        W, A = env.n_worlds, env.n_agents
        self.onboard = Onboard(env, params.column_radius)
        self.tracks = NeighbourTracks(
            W, A, env.params.dt, params.velocity_time_constant, interval=1, length=1,
            n_neighbours=self.onboard.n_neighbours,
        )  # fmt: skip
        self.aim = WaypointAim(W, A, params.lead_distance)
        self._terms = np.zeros((W, A, len(RULES), 3))
        self._episodes = EpisodeWatch(env)

    def rules(self, obs: np.ndarray) -> dict[str, np.ndarray]:
        """Advance the onboard memory by one observation; each rule's acceleration (W, A, 3)."""
        self._update(obs)
        return {name: self._terms[:, :, i].copy() for i, name in enumerate(RULES)}

    def act(self, obs: np.ndarray) -> np.ndarray:
        seen = self._update(obs)
        acc = clip_norm(self._terms.sum(axis=2), self.params.max_acceleration)
        return to_action(self.env, acc, seen.yaw)

    def _update(self, obs: np.ndarray) -> Perception:
        p = self.params
        seen = self.onboard.perceive(obs)
        new = self._episodes.new()
        self.tracks.update(seen, new)
        aim = self.aim.update(seen, self.tracks.odometry, new)
        _rules_kernel(
            np.ascontiguousarray(seen.velocity),
            np.ascontiguousarray(seen.informed),
            np.ascontiguousarray(aim),
            self.tracks.relative,
            self.tracks.velocity,
            np.ascontiguousarray(seen.obstacles),
            np.ascontiguousarray(seen.obstacle_valid),
            p.cruise_speed,
            p.position_gain,
            p.goal_gain,
            p.separation_distance,
            p.contact_distance,
            p.separation_gain,
            p.cohesion_gain,
            p.alignment_gain,
            p.obstacle_distance,
            p.obstacle_gain,
            p.steer_gain,
            p.body_radius,
            self._terms,
        )
        return seen


@nb.njit(cache=True, parallel=True)
def _rules_kernel(
    velocity,
    informed,
    aim,
    rel,
    nb_velocity,
    obstacles,
    valid,
    cruise,
    kp,
    k_goal,
    d_sep,
    contact,
    k_sep,
    k_coh,
    k_ali,
    d_obs,
    k_obs,
    k_steer,
    body,
    out,
):
    n_worlds, n_agents = velocity.shape[0], velocity.shape[1]
    n_nb = rel.shape[2]
    n_obs = obstacles.shape[2]
    for w in nb.prange(n_worlds):
        for a in range(n_agents):
            for t in range(5):
                for d in range(3):
                    out[w, a, t, d] = 0.0
            v = velocity[w, a]
            # Separation (eq. 4.11): the distance discounts height differences by half so
            # that flying above one another, which the simulator does not punish through
            # downwash, still counts as close. The push follows that distance's gradient,
            # mostly sideways: pushed straight down, an agent below another (with no
            # waypoint to hold its height) would be driven into the floor.
            for k in range(n_nb):
                r = rel[w, a, k]
                dist = np.sqrt(r[0] * r[0] + r[1] * r[1] + 0.25 * r[2] * r[2])
                if 1e-9 < dist < d_sep:
                    push = k_sep * (d_sep - dist) / (d_sep - contact)
                    out[w, a, 0, 0] -= push * r[0] / dist
                    out[w, a, 0, 1] -= push * r[1] / dist
                    out[w, a, 0, 2] -= push * 0.25 * r[2] / dist
            if n_nb > 0:
                for d in range(3):
                    centre = 0.0
                    mean_v = 0.0
                    for k in range(n_nb):
                        centre += rel[w, a, k, d]
                        mean_v += nb_velocity[w, a, k, d]
                    out[w, a, 1, d] = k_coh * centre / n_nb  # cohesion, eq. 4.12
                    out[w, a, 2, d] = k_ali * (mean_v / n_nb - v[d])  # alignment, eq. 4.13
            if informed[w, a]:
                g = aim[w, a]
                dist = np.sqrt(g[0] * g[0] + g[1] * g[1] + g[2] * g[2])
                if dist > 1e-9:
                    speed = min(cruise, kp * dist)
                    for d in range(3):
                        out[w, a, 3, d] = k_goal * (speed * g[d] / dist - v[d])
            # Obstacles: a radial push alone stalls an agent flying straight at a trunk,
            # so, as Reynolds's steer-to-avoid, the part of the velocity heading at the
            # obstacle is also turned sideways, toward the side the agent already drifts.
            vh = np.sqrt(v[0] * v[0] + v[1] * v[1])
            for j in range(n_obs):
                if not valid[w, a, j]:
                    continue
                px, py = obstacles[w, a, j, 0], obstacles[w, a, j, 1]
                rng = np.sqrt(px * px + py * py)
                gap = max(rng - body, 0.05)
                if gap >= d_obs or rng < 1e-9:
                    continue
                ux, uy = px / rng, py / rng
                strength = 1.0 / gap - 1.0 / d_obs
                out[w, a, 4, 0] -= k_obs * strength * ux
                out[w, a, 4, 1] -= k_obs * strength * uy
                toward = (v[0] * ux + v[1] * uy) / vh if vh > 1e-6 else 0.0
                if toward > 0.0:
                    sx = v[0] - (v[0] * ux + v[1] * uy) * ux
                    sy = v[1] - (v[0] * ux + v[1] * uy) * uy
                    s = np.sqrt(sx * sx + sy * sy)
                    if s < 1e-6:  # dead ahead: turn left, a fixed convention
                        sx, sy, s = -uy, ux, 1.0
                    out[w, a, 4, 0] += k_steer * strength * toward * sx / s
                    out[w, a, 4, 1] += k_steer * strength * toward * sy / s

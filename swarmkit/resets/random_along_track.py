"""Episodes start at a random point along the track's polyline, in the start formation.

A world starts at the track's start with probability ``1 - p_random``; otherwise its
swarm is placed at a uniformly drawn point of the polyline (start centroid, waypoint 1,
waypoint 2, ...), its formation turned to the heading of that segment, flying to the
segment's end waypoint. A draw that would put an agent near an obstacle or outside the
bounds falls back to the start.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from swarmkit.core.errors import require
from swarmkit.core.registry import RESETS
from swarmkit.resets.base import ResetStrategy


@RESETS.register("random_along_track")
class RandomAlongTrack(ResetStrategy):
    @dataclass
    class Params:
        p_random: float = 0.5  # probability of a random start along the track

        def __post_init__(self) -> None:
            require(0 <= self.p_random <= 1, "p_random", self.p_random, "must lie in [0, 1]")

    def __init__(self, params: Params, env) -> None:
        super().__init__(params, env)
        track = env.track
        self.points = np.vstack([track.start_centre[None], track.positions])
        seg = np.diff(self.points, axis=0)
        self.lengths = np.linalg.norm(seg, axis=1)
        self.headings = np.arctan2(seg[:, 1], seg[:, 0])
        self.offsets = track.starts[: env.n_agents] - track.start_centre

    def reset(self, worlds: np.ndarray) -> None:
        env = self.env
        env.start_swarms(worlds)
        chosen = worlds[env.rng.random(len(worlds)) < self.params.p_random]
        n = len(chosen)
        if n == 0:
            return
        # Uniform in arc length over the whole polyline.
        s = env.rng.random(n) * self.lengths.sum()
        seg = np.minimum(
            np.searchsorted(np.cumsum(self.lengths), s, side="right"), len(self.lengths) - 1
        )
        u = (s - np.concatenate([[0.0], np.cumsum(self.lengths)])[seg]) / self.lengths[seg]
        centre = self.points[seg] + u[:, None] * (self.points[seg + 1] - self.points[seg])
        turn = self.headings[seg] - self.headings[0]
        c, si = np.cos(turn)[:, None], np.sin(turn)[:, None]
        ox, oy, oz = self.offsets[:, 0][None], self.offsets[:, 1][None], self.offsets[:, 2][None]
        pos = np.stack(
            [
                centre[:, 0:1] + c * ox - si * oy,
                centre[:, 1:2] + si * ox + c * oy,
                centre[:, 2:3] + oz + 0 * ox,
            ],
            axis=-1,
        )
        flat = pos.reshape(-1, 3)
        r = env.collision_radius
        ok = (env.world.sdf(flat) > 2.0 * r) & env.world.inside_bounds(flat, r)
        ok = ok.reshape(n, env.n_agents).all(axis=1)
        chosen, pos, seg, turn = chosen[ok], pos[ok], seg[ok], turn[ok]
        if len(chosen) == 0:
            return
        yaw = np.repeat(env.track.start_yaw + turn, env.n_agents)
        env.state[chosen] = env.dynamics.initial_state(pos.reshape(-1, 3), yaw).reshape(
            len(chosen), env.n_agents, -1
        )
        env.wp_index[chosen] = seg[:, None]

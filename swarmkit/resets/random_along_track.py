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
from swarmkit.core.reset import ResetStrategy


@RESETS.register("random_along_track")
class RandomAlongTrack(ResetStrategy):
    @dataclass
    class Params:
        p_random: float = 0.5  # probability of a random start along the track

        def __post_init__(self) -> None:
            require(0 <= self.p_random <= 1, "p_random", self.p_random, "must lie in [0, 1]")

    def reset(self, worlds: np.ndarray) -> None:
        env = self.env
        env.start_swarms(worlds)
        chosen = worlds[env.rng.random(len(worlds)) < self.params.p_random]
        n = len(chosen)
        if n == 0:
            return
        # Each world's polyline, start centre then waypoints; the rows past its waypoint
        # count repeat the last one, segments of length 0 that no draw lands on.
        b = env.worlds
        points = np.concatenate([b.start_centre[chosen][:, None], b.wp_position[chosen]], axis=1)
        seg_vec = np.diff(points, axis=1)
        lengths = np.linalg.norm(seg_vec, axis=2)
        headings = np.arctan2(seg_vec[..., 1], seg_vec[..., 0])
        cum = np.cumsum(lengths, axis=1)
        total = cum[:, -1]
        n_seg = b.n_waypoints[chosen]
        # Uniform in arc length over the whole polyline.
        s = env.rng.random(n) * total
        seg = np.minimum((cum <= s[:, None]).sum(axis=1), n_seg - 1)
        rows = np.arange(n)
        before = np.concatenate([np.zeros((n, 1)), cum], axis=1)[rows, seg]
        u = (s - before) / lengths[rows, seg]
        a, z = points[rows, seg], points[rows, seg + 1]
        centre = a + u[:, None] * (z - a)
        turn = headings[rows, seg] - headings[:, 0]
        offsets = b.starts[chosen] - b.start_centre[chosen][:, None]
        c, si = np.cos(turn)[:, None], np.sin(turn)[:, None]
        ox, oy, oz = offsets[..., 0], offsets[..., 1], offsets[..., 2]
        pos = np.stack(
            [
                centre[:, 0:1] + c * ox - si * oy,
                centre[:, 1:2] + si * ox + c * oy,
                centre[:, 2:3] + oz + 0 * ox,
            ],
            axis=-1,
        )
        r = env.collision_radius
        ok = (b.obstacle_distance(chosen, pos) > 2.0 * r) & b.inside_bounds(chosen, pos, r)
        ok = ok.all(axis=1)
        chosen, pos, seg, turn = chosen[ok], pos[ok], seg[ok], turn[ok]
        if len(chosen) == 0:
            return
        yaw = np.repeat(b.start_yaw[chosen] + turn, env.n_agents)
        env.state[chosen] = env.dynamics.initial_state(pos.reshape(-1, 3), yaw).reshape(
            len(chosen), env.n_agents, -1
        )
        env.wp_index[chosen] = seg[:, None]

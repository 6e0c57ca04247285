"""Rewind resets: a world whose swarm crashed flies the seconds before the crash again.

Every ``every`` seconds of an episode the swarm state of each world (every agent's
dynamics state and waypoint progress) is kept in a short ring. When a world's episode
ends in one of the ``ends`` (by default a contact with an obstacle or another agent),
its next episode restarts, with probability ``p_rewind``, from the latest state kept at
least ``back`` seconds before the crash, in the same layout and on the same track: the
states that lead into a crash, a few percent of what a policy flies, recur until the
swarm gets through them or ``max_rewinds`` restarts in a row have been spent on that
crash. Otherwise, and when no state that old exists, the episode starts at the track's
start.

Useful where the rare hard states are what a policy fails on: imitating a teacher
(DAgger labels every restarted state) or PPO on a map where one section ends most
episodes. A rewound episode starts with its step count at zero, so it is scored in the
training's episode statistics as an episode of its own; evaluations always start at the
track's start.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Literal

import numpy as np

from swarmkit.core.episode import END_REASONS, RUNNING
from swarmkit.core.errors import require
from swarmkit.core.registry import RESETS
from swarmkit.core.reset import ResetStrategy


@RESETS.register("rewind")
class Rewind(ResetStrategy):
    """Restart a crashed world from a swarm state kept a few seconds before its crash."""

    @dataclass
    class Params:
        p_rewind: float = 0.5  # probability that a crashed world restarts before its crash
        back: float = 2.0  # s, the restart state is at least this long before the crash
        every: float = 0.5  # s, how often each world's swarm state is kept
        max_rewinds: int = 3  # restarts in a row from one crash before a fresh start
        # the end reasons that rewind: contacts with obstacles, other agents, the bounds
        ends: list[Literal["obstacle", "agent", "bounds"]] = field(
            default_factory=lambda: ["obstacle", "agent"]
        )

        def __post_init__(self) -> None:
            require(0 <= self.p_rewind <= 1, "p_rewind", self.p_rewind, "must lie in [0, 1]")
            require(self.back > 0, "back", self.back, "must be positive (s)")
            require(self.every > 0, "every", self.every, "must be positive (s)")
            require(self.max_rewinds >= 1, "max_rewinds", self.max_rewinds, "must be >= 1")
            require(len(self.ends) > 0, "ends", self.ends, "must name at least one end reason")

    def __init__(self, params: Params, env) -> None:
        super().__init__(params, env)
        dt = env.params.dt
        self.every_steps = max(1, round(params.every / dt))
        self.back_steps = max(1, math.ceil(params.back / dt))
        # Enough slots that one kept at least `back` before any crash is still there.
        depth = math.ceil(self.back_steps / self.every_steps) + 1
        W, A = env.n_worlds, env.n_agents
        self.state = np.zeros((depth, W, A, env.state.shape[-1]))
        self.wp_index = np.zeros((depth, W, A), dtype=env.wp_index.dtype)
        self.kept_step = np.zeros((depth, W), dtype=np.int64)  # the episode's step then
        self.kept_episode = np.full((depth, W), -1, dtype=np.int64)  # whose episode
        self.end_codes = np.array([END_REASONS.index(e) for e in params.ends], dtype=np.int8)
        self.keeps_scene = env.scene.per_world or env.scene.random
        # A crash's restart state, chosen when it ends and used at its reset.
        self.pending = np.full(W, -1, dtype=np.int64)  # ring slot, -1: none
        self.pending_seed = np.zeros(W, dtype=np.int64)
        self.pending_track: dict[str, np.ndarray] = {}
        if self.keeps_scene:
            probe = env.scene.track_arrays(np.arange(W))
            self.pending_track = {k: np.zeros_like(v) for k, v in probe.items()}
        self.rewinds = np.zeros(W, dtype=np.int64)  # restarts in a row of each world
        self.n_rewound = 0  # episodes restarted before a crash since the env was built

    def clear(self) -> None:
        self.kept_episode[:] = -1
        self.pending[:] = -1
        self.rewinds[:] = 0

    def counts(self) -> dict[str, int]:
        return {"rewound": self.n_rewound}

    def after_step(self, passed: np.ndarray, reason: np.ndarray) -> None:
        env = self.env
        # Each running world keeps its state every `every` of its episode.
        steps = env.steps
        due = np.flatnonzero((steps % self.every_steps == 0) & (reason == RUNNING))
        if len(due):
            slot = (steps[due] // self.every_steps) % self.state.shape[0]
            self.state[slot, due] = env.state[due]
            self.wp_index[slot, due] = env.wp_index[due]
            self.kept_step[slot, due] = steps[due]
            self.kept_episode[slot, due] = env.episode_count[due]
        crashed = np.flatnonzero(np.isin(reason, self.end_codes))
        if len(crashed) == 0:
            return
        # For each crashed world, the latest state of this episode at least `back` old.
        age = env.steps[crashed][None, :] - self.kept_step[:, crashed]
        usable = (self.kept_episode[:, crashed] == env.episode_count[crashed][None, :]) & (
            age >= self.back_steps
        )
        newest = np.where(usable, self.kept_step[:, crashed], -1)
        slot = np.argmax(newest, axis=0)
        found = usable.any(axis=0)
        worlds, slot = crashed[found], slot[found]
        self.pending[worlds] = slot
        if self.keeps_scene and len(worlds):
            self.pending_seed[worlds] = env.worlds.layout_seed[worlds]
            for key, value in env.scene.track_arrays(worlds).items():
                self.pending_track[key][worlds] = value

    def reset(self, worlds: np.ndarray) -> None:
        env = self.env
        env.start_swarms(worlds)
        slot = self.pending[worlds]
        self.pending[worlds] = -1
        draw = env.rng.random(len(worlds)) < self.params.p_rewind
        use = (slot >= 0) & draw & (self.rewinds[worlds] < self.params.max_rewinds)
        self.rewinds[worlds[~use]] = 0
        chosen, slot = worlds[use], slot[use]
        if len(chosen) == 0:
            return
        self.rewinds[chosen] += 1
        self.n_rewound += len(chosen)
        env.state[chosen] = self.state[slot, chosen]
        env.wp_index[chosen] = self.wp_index[slot, chosen]
        if self.keeps_scene:
            track = {k: v[chosen] for k, v in self.pending_track.items()}
            env.scene.restore(chosen, self.pending_seed[chosen], track)

"""Checkpoint resets (thesis section 4.2.5).

When any agent of a world passes a waypoint, the full swarm state (every agent's
dynamics state and waypoint progress) is stored for that waypoint with probability
``p_save``, up to ``capacity`` per waypoint with the oldest replaced. A reset starts
from a stored checkpoint with probability ``p_reset``, else from the track's start,
so later parts of a long track are seen as often as its beginning.

The thesis kept 8 checkpoints per waypoint in each environment. Every world of an env
flies the same map and track, so swarmkit keeps, by default, one pool per waypoint for
all worlds: 256 checkpoints, half of what 64 worlds x 8 hold between them, at a
memory that does not grow with the swarm.
"""

from __future__ import annotations

from dataclasses import dataclass

import numba as nb
import numpy as np

from swarmkit.core.episode import RUNNING
from swarmkit.core.errors import require
from swarmkit.core.registry import RESETS
from swarmkit.core.reset import ResetStrategy


@RESETS.register("checkpoint")
class Checkpoint(ResetStrategy):
    """Checkpoint resets, with one pool per waypoint for all worlds or one buffer per world.

    With ``shared`` (the default) a checkpoint saved in one world can restart any
    other, and the buffers take ``capacity`` swarm states per waypoint for the whole
    env: a fixed size. Without it each world keeps ``capacity`` of its own, which costs
    ``capacity x waypoints x state`` bytes per agent. Restores are exact either way: the
    full dynamics state and waypoint progress.
    """

    @dataclass
    class Params:
        p_save: float = 0.2  # probability of storing the swarm state at a waypoint pass
        p_reset: float = 0.5  # probability that a reset restores a stored checkpoint
        capacity: int = 256  # checkpoints kept per waypoint (per world unless shared)
        shared: bool = True  # one pool per waypoint for every world instead of per world

        def __post_init__(self) -> None:
            require(0 <= self.p_save <= 1, "p_save", self.p_save, "must lie in [0, 1]")
            require(0 <= self.p_reset <= 1, "p_reset", self.p_reset, "must lie in [0, 1]")
            require(self.capacity >= 1, "capacity", self.capacity, "must be at least 1")

    def __init__(self, params: Params, env) -> None:
        super().__init__(params, env)
        A, K, C = env.n_agents, env.max_waypoints, params.capacity
        G = 1 if params.shared else env.n_worlds  # buffer groups
        self.state = np.zeros((G, K, C, A, env.state.shape[-1]))
        self.wp_index = np.zeros((G, K, C, A), dtype=np.int32)
        # Where worlds differ (their own layouts, random tracks) a checkpoint also keeps
        # its world's layout seed and track, and is restored into them.
        self.keeps_scene = env.scene.per_world or env.scene.random
        self.layout_seed = np.zeros((G, K, C) if self.keeps_scene else (0,), dtype=np.int64)
        self.track: dict[str, np.ndarray] = {}
        if self.keeps_scene:
            probe = env.scene.track_arrays(np.zeros(1, dtype=np.int64))
            self.track = {
                key: np.zeros((G, K, C, *v.shape[1:]), dtype=v.dtype) for key, v in probe.items()
            }
        self.count = np.zeros((G, K), dtype=np.int64)
        self.next_slot = np.zeros((G, K), dtype=np.int64)

    def group(self, worlds: np.ndarray) -> np.ndarray:
        """The buffer group of each world: itself, or 0 when the buffers are shared."""
        return np.zeros_like(worlds) if self.params.shared else worlds

    def clear(self) -> None:
        self.count[:] = 0
        self.next_slot[:] = 0

    def after_step(self, passed: np.ndarray, reason: np.ndarray) -> None:
        # A state at the moment of a crash or of the end is not worth restarting from.
        worlds = _passing_worlds(passed, reason, RUNNING)
        if len(worlds) == 0:
            return
        worlds = worlds[self.env.rng.random(len(worlds)) < self.params.p_save]
        if len(worlds) == 0:
            return
        env = self.env
        C = self.params.capacity
        # The waypoint just passed; if several agents passed different ones, the furthest.
        k = np.where(passed[worlds], env.wp_index[worlds] - 1, -1).max(axis=1)
        g = self.group(worlds)
        # Several worlds can save into one shared buffer in the same step: they take
        # consecutive slots in world order, as if saved one after another, and only the
        # last `capacity` of them are kept.
        key = g * self.count.shape[1] + k
        order = np.argsort(key, kind="stable")
        keys, first, n_saved = np.unique(key[order], return_index=True, return_counts=True)
        rank = np.empty(len(worlds), dtype=np.int64)
        rank[order] = np.arange(len(worlds)) - np.repeat(first, n_saved)
        n_of = np.empty(len(worlds), dtype=np.int64)
        n_of[order] = np.repeat(n_saved, n_saved)
        keep = rank >= n_of - C
        worlds, k, g, rank = worlds[keep], k[keep], g[keep], rank[keep]
        slot = (self.next_slot[g, k] + rank) % C
        self.state[g, k, slot] = env.state[worlds]
        self.wp_index[g, k, slot] = env.wp_index[worlds]
        if self.keeps_scene:
            self.layout_seed[g, k, slot] = env.worlds.layout_seed[worlds]
            for key, value in env.scene.track_arrays(worlds).items():
                self.track[key][g, k, slot] = value
        gk = np.divmod(keys, self.count.shape[1])
        self.next_slot[gk] = (self.next_slot[gk] + n_saved) % C
        self.count[gk] = np.minimum(self.count[gk] + n_saved, C)

    def reset(self, worlds: np.ndarray) -> None:
        env = self.env
        env.start_swarms(worlds)
        stored = self.count[self.group(worlds)] > 0
        use = stored.any(axis=1) & (env.rng.random(len(worlds)) < self.params.p_reset)
        chosen = worlds[use]
        if len(chosen) == 0:
            return
        g = self.group(chosen)
        # A waypoint uniformly among those holding checkpoints, then one of its entries.
        mask = stored[use]
        pick = env.rng.random(len(chosen)) * mask.sum(axis=1)
        k = np.argmax(np.cumsum(mask, axis=1) > pick[:, None], axis=1)
        entry = (env.rng.random(len(chosen)) * self.count[g, k]).astype(np.int64)
        env.state[chosen] = self.state[g, k, entry]
        env.wp_index[chosen] = self.wp_index[g, k, entry]
        if self.keeps_scene:
            track = {key: v[g, k, entry] for key, v in self.track.items()}
            env.scene.restore(chosen, self.layout_seed[g, k, entry], track)


@nb.njit(cache=True)
def _passing_worlds(passed, reason, running):
    """Indices of the worlds still running where some agent passed a waypoint this step."""
    found = np.empty(passed.shape[0], dtype=np.int64)
    n = 0
    for w in range(passed.shape[0]):
        if reason[w] != running:
            continue
        for a in range(passed.shape[1]):
            if passed[w, a]:
                found[n] = w
                n += 1
                break
    return found[:n]

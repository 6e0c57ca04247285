"""A memory of recent observations: the last few frames of every agent, stacked.

A policy that sees one frame knows where things are, not where they were. With
``env.obs_frames: k`` and ``env.obs_frame_every: n`` the env hands the policy, for every
agent, its sensor's observation now and ``n``, ``2n`` ... ``(k - 1) n`` steps ago, newest
first: ``[o(t), o(t - n), ..., o(t - (k - 1) n)]``, ``k * obs_dim`` values. The newest
frame comes first, so every block of the sensor's layout is found at the same place as
without a memory. At the start of an episode there is no past yet: every frame holds the
first observation, as if the swarm had stood there for ``(k - 1) n`` steps.

The frames live in one ring per agent of ``(k - 1) n + 1`` observations; a step writes
one and gathers ``k``, in one Numba kernel parallel over worlds.
"""

from __future__ import annotations

import numba as nb
import numpy as np


class ObservationHistory:
    """The rings of every world and agent, and the stacked observations built from them.

    ``stacked`` (W, A, frames * obs_dim) float32 is the observation the policy sees; it is
    rewritten in place by :meth:`push` (every world stepped) and :meth:`restart` (worlds
    that begin an episode).
    """

    def __init__(self, n_worlds: int, n_agents: int, obs_dim: int, frames: int, every: int):
        self.frames, self.every = int(frames), int(every)
        self.length = (self.frames - 1) * self.every + 1
        self.ring = np.zeros((n_worlds, n_agents, self.length, obs_dim), dtype=np.float32)
        self.stacked = np.zeros((n_worlds, n_agents, self.frames * obs_dim), dtype=np.float32)
        self.head = 0  # the ring slot of the newest frame, the same in every world

    def push(self, obs: np.ndarray) -> None:
        """Every world stepped: ``obs`` (W, A, obs_dim) is the newest frame of each agent."""
        self.head = (self.head + 1) % self.length
        _push(obs, self.ring, self.head, self.every, self.frames, self.stacked)

    def restart(self, obs: np.ndarray, worlds: np.ndarray) -> None:
        """``worlds`` begin an episode: their every frame is their row of ``obs``."""
        _restart(obs, np.asarray(worlds, dtype=np.int64), self.ring, self.frames, self.stacked)


@nb.njit(cache=True, parallel=True)
def _push(obs, ring, head, every, frames, stacked):
    W, A, D = obs.shape
    L = ring.shape[2]
    for w in nb.prange(W):
        for a in range(A):
            for d in range(D):
                ring[w, a, head, d] = obs[w, a, d]
            for f in range(frames):
                slot = (head - f * every) % L
                o = f * D
                for d in range(D):
                    stacked[w, a, o + d] = ring[w, a, slot, d]


@nb.njit(cache=True, parallel=True)
def _restart(obs, worlds, ring, frames, stacked):
    A, D = obs.shape[1], obs.shape[2]
    L = ring.shape[2]
    for i in nb.prange(worlds.shape[0]):
        w = worlds[i]
        for a in range(A):
            for s in range(L):
                for d in range(D):
                    ring[w, a, s, d] = obs[w, a, d]
            for f in range(frames):
                o = f * D
                for d in range(D):
                    stacked[w, a, o + d] = obs[w, a, d]

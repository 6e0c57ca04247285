"""Velocity-alignment penalty (eq. 4.13, Boids): an agent's velocity against the others' mean."""

from __future__ import annotations

from dataclasses import dataclass

import numba as nb
import numpy as np

from swarmkit.core.registry import REWARDS
from swarmkit.core.reward import FusedTerm, RewardTerm, StepContext
from swarmkit.rewards.base import _deviation_from_others_mean, deviation_value


@nb.njit(cache=True, inline="always")
def _velocity_alignment_fused(velocity, w, a):
    # The sums run in the same order as in _deviation_from_others_mean, so the fused pass
    # gives the same bits; with few agents per world summing per agent costs little.
    n_agents = velocity.shape[1]
    if n_agents < 2:
        return 0.0
    s0 = 0.0
    s1 = 0.0
    s2 = 0.0
    for i in range(n_agents):
        s0 += velocity[w, i, 0]
        s1 += velocity[w, i, 1]
        s2 += velocity[w, i, 2]
    return deviation_value(velocity, s0, s1, s2, 1.0 / (n_agents - 1), w, a)


@REWARDS.register("velocity_alignment")
class VelocityAlignment(RewardTerm):
    """``|v_j - mean of the others' velocities|`` in m/s; 0 for a swarm of one."""

    @dataclass
    class Params:
        pass

    def fused(self) -> FusedTerm:
        return FusedTerm(_velocity_alignment_fused, ("velocity",))

    def compute(self, ctx: StepContext, out: np.ndarray) -> None:
        _deviation_from_others_mean(ctx.velocity, out)  # eq. 4.13

"""Cohesion penalty (eq. 4.12, Boids): distance of an agent from the centre of the others."""

from __future__ import annotations

from dataclasses import dataclass

import numba as nb
import numpy as np

from swarmkit.core.registry import REWARDS
from swarmkit.core.reward import FusedTerm, RewardTerm, StepContext
from swarmkit.rewards.base import _deviation_from_others_mean, deviation_value


@nb.njit(cache=True, inline="always")
def _cohesion_fused(position, w, a):
    # The sums run in the same order as in _deviation_from_others_mean, so the fused pass
    # gives the same bits; with few agents per world summing per agent costs little.
    n_agents = position.shape[1]
    if n_agents < 2:
        return 0.0
    s0 = 0.0
    s1 = 0.0
    s2 = 0.0
    for i in range(n_agents):
        s0 += position[w, i, 0]
        s1 += position[w, i, 1]
        s2 += position[w, i, 2]
    return deviation_value(position, s0, s1, s2, 1.0 / (n_agents - 1), w, a)


@REWARDS.register("cohesion")
class Cohesion(RewardTerm):
    """``|p_j - mean of the others' positions|`` in m; 0 for a swarm of one."""

    @dataclass
    class Params:
        pass

    def fused(self) -> FusedTerm:
        return FusedTerm(_cohesion_fused, ("position",))

    def compute(self, ctx: StepContext, out: np.ndarray) -> None:
        _deviation_from_others_mean(ctx.position, out)  # eq. 4.12

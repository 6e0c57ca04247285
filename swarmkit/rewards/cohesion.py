"""Cohesion penalty (eq. 4.12, Boids): distance of an agent from the centre of the others."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from swarmkit.core.registry import REWARDS
from swarmkit.rewards.base import (
    FusedKind,
    RewardTerm,
    StepContext,
    _deviation_from_others_mean,
)


@REWARDS.register("cohesion")
class Cohesion(RewardTerm):
    """``|p_j - mean of the others' positions|`` in m; 0 for a swarm of one."""

    @dataclass
    class Params:
        pass

    def fused(self) -> tuple[int, tuple[float, ...]]:
        return FusedKind.COHESION, ()

    def compute(self, ctx: StepContext, out: np.ndarray) -> None:
        _deviation_from_others_mean(ctx.position, out)  # eq. 4.12

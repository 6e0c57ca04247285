"""Velocity-alignment penalty (eq. 4.13, Boids): an agent's velocity against the others' mean."""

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


@REWARDS.register("velocity_alignment")
class VelocityAlignment(RewardTerm):
    """``|v_j - mean of the others' velocities|`` in m/s; 0 for a swarm of one."""

    @dataclass
    class Params:
        pass

    def fused(self) -> tuple[int, tuple[float, ...]]:
        return FusedKind.VELOCITY_ALIGNMENT, ()

    def compute(self, ctx: StepContext, out: np.ndarray) -> None:
        _deviation_from_others_mean(ctx.velocity, out)  # eq. 4.13

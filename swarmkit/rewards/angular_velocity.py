"""Angular-velocity penalty (eq. 4.10): discourages attitude flicks no real airframe can copy."""

from __future__ import annotations

from dataclasses import dataclass

import numba as nb
import numpy as np

from swarmkit.core.registry import REWARDS
from swarmkit.core.reward import FusedTerm, RewardTerm, StepContext


@nb.njit(cache=True, inline="always")
def angular_velocity_value(omega, w, a):
    """|omega| of agent ``a`` of world ``w`` (eq. 4.10, unweighted)."""
    o0 = omega[w, a, 0]
    o1 = omega[w, a, 1]
    o2 = omega[w, a, 2]
    # The norm is frame-independent, so the body-frame rate serves.
    return np.sqrt(o0 * o0 + o1 * o1 + o2 * o2)


@nb.njit(cache=True, parallel=True)
def _angular_velocity_kernel(omega, out):
    for w in nb.prange(out.shape[0]):
        for a in range(out.shape[1]):
            out[w, a] = angular_velocity_value(omega, w, a)


@REWARDS.register("angular_velocity")
class AngularVelocity(RewardTerm):
    """``|omega|`` in rad/s."""

    @dataclass
    class Params:
        pass

    def fused(self) -> FusedTerm:
        return FusedTerm(angular_velocity_value, ("omega",))

    def compute(self, ctx: StepContext, out: np.ndarray) -> None:
        _angular_velocity_kernel(ctx.omega, out)

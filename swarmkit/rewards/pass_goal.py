"""Pass-goal reward (eq. 4.4): a bonus for flying through a waypoint, largest at its centre."""

from __future__ import annotations

from dataclasses import dataclass

import numba as nb
import numpy as np

from swarmkit.core.registry import REWARDS
from swarmkit.core.reward import FusedTerm, RewardTerm, StepContext


@nb.njit(cache=True, inline="always")
def pass_goal_value(passed, active, pass_point, target, target_radius, w, a):
    """The pass-goal bonus of agent ``a`` of world ``w`` (unweighted)."""
    if not (passed[w, a] and active[w, a]):
        return 0.0
    d0 = pass_point[w, a, 0] - target[w, a, 0]
    d1 = pass_point[w, a, 1] - target[w, a, 1]
    d2 = pass_point[w, a, 2] - target[w, a, 2]
    # eq. 4.4, measured where the segment crossed the waypoint's plane rather than at the
    # post-step position, which lies up to |v| dt beyond it.
    return np.exp(-np.sqrt(d0 * d0 + d1 * d1 + d2 * d2) / target_radius[w, a])


@nb.njit(cache=True, parallel=True)
def _pass_goal_kernel(passed, active, pass_point, target, target_radius, out):
    for w in nb.prange(out.shape[0]):
        for a in range(out.shape[1]):
            out[w, a] = pass_goal_value(passed, active, pass_point, target, target_radius, w, a)


@REWARDS.register("pass_goal")
class PassGoal(RewardTerm):
    """``exp(-|p_pass - p_g| / alpha)`` on the step an agent passes its waypoint, else 0."""

    @dataclass
    class Params:
        pass

    def fused(self) -> FusedTerm:
        return FusedTerm(
            pass_goal_value, ("passed", "active", "pass_point", "target", "target_radius")
        )

    def compute(self, ctx: StepContext, out: np.ndarray) -> None:
        _pass_goal_kernel(
            ctx.passed, ctx.active, ctx.pass_point, ctx.target, ctx.target_radius, out
        )

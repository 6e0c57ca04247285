"""Progress reward (eq. 4.5): the distance gained toward the next waypoint in one step."""

from __future__ import annotations

from dataclasses import dataclass

import numba as nb
import numpy as np

from swarmkit.core.registry import REWARDS
from swarmkit.core.reward import FusedTerm, RewardTerm, StepContext


@nb.njit(cache=True, inline="always")
def progress_value(prev_position, position, target, active, w, a):
    """The progress of agent ``a`` of world ``w`` (the term's value, unweighted)."""
    if not active[w, a]:
        # A finished agent has no waypoint to approach; rewarding distance to its last
        # one would pay it for hovering there.
        return 0.0
    p0 = prev_position[w, a, 0] - target[w, a, 0]
    p1 = prev_position[w, a, 1] - target[w, a, 1]
    p2 = prev_position[w, a, 2] - target[w, a, 2]
    q0 = position[w, a, 0] - target[w, a, 0]
    q1 = position[w, a, 1] - target[w, a, 1]
    q2 = position[w, a, 2] - target[w, a, 2]
    # eq. 4.5, against the waypoint targeted at the start of the step, so the step that
    # passes it is not scored against the following one.
    return np.sqrt(p0 * p0 + p1 * p1 + p2 * p2) - np.sqrt(q0 * q0 + q1 * q1 + q2 * q2)


@nb.njit(cache=True, parallel=True)
def _progress_kernel(prev_position, position, target, active, out):
    for w in nb.prange(out.shape[0]):
        for a in range(out.shape[1]):
            out[w, a] = progress_value(prev_position, position, target, active, w, a)


@REWARDS.register("progress")
class Progress(RewardTerm):
    """``|p_prev - p_g| - |p - p_g|`` for active agents (m, positive when approaching)."""

    @dataclass
    class Params:
        pass

    def fused(self) -> FusedTerm:
        return FusedTerm(progress_value, ("prev_position", "position", "target", "active"))

    def compute(self, ctx: StepContext, out: np.ndarray) -> None:
        _progress_kernel(ctx.prev_position, ctx.position, ctx.target, ctx.active, out)

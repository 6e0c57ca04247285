"""Collide penalty (eq. 4.6): 1 for an agent that hit an obstacle, another agent or the bounds."""

from __future__ import annotations

from dataclasses import dataclass

import numba as nb
import numpy as np

from swarmkit.core.registry import REWARDS
from swarmkit.core.reward import FusedTerm, RewardTerm, StepContext


@nb.njit(cache=True, inline="always")
def collide_value(collided, shared, w, a):
    """1 if agent ``a`` of world ``w`` collided (with ``shared``: if any agent did), else 0."""
    if collided[w, a]:
        return 1.0
    if shared:
        for i in range(collided.shape[1]):
            if collided[w, i]:
                return 1.0
    return 0.0


@nb.njit(cache=True, inline="always")
def _collide_fused(collided, params, w, a):
    return collide_value(collided, params[0] != 0.0, w, a)


@nb.njit(cache=True, parallel=True)
def _collide_kernel(collided, shared, out):
    for w in nb.prange(out.shape[0]):
        for a in range(out.shape[1]):
            out[w, a] = collide_value(collided, shared, w, a)


@REWARDS.register("collide")
class Collide(RewardTerm):
    """1 where the agent collided this step (eq. 4.6), else 0.

    With ``shared`` every agent of a world where any agent collided gets it, so the shared
    policy also pays for causing a neighbour's crash, not only for suffering one.
    """

    @dataclass
    class Params:
        shared: bool = False  # penalise the whole world's swarm for any collision, true/false

    def fused(self) -> FusedTerm:
        return FusedTerm(_collide_fused, ("collided", "params"), (float(bool(self.params.shared)),))

    def compute(self, ctx: StepContext, out: np.ndarray) -> None:
        _collide_kernel(ctx.collided, bool(self.params.shared), out)

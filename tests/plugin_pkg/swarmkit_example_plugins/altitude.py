"""A reward term that penalizes flying away from a desired height.

It joins swarmkit's fused reward pass through its per-agent function, with no edit to
swarmkit: ``fused()`` names the function, its inputs and its parameters.
"""

from __future__ import annotations

from dataclasses import dataclass

import numba as nb
import numpy as np

from swarmkit.core.errors import require
from swarmkit.core.reward import FusedTerm, RewardTerm, StepContext


@nb.njit(cache=True, inline="always")
def altitude_value(position, params, w, a):
    """|z - height| of agent ``a`` of world ``w``, m (unweighted)."""
    return abs(position[w, a, 2] - params[0])


@nb.njit(cache=True, parallel=True)
def _altitude_kernel(position, params, out):
    for w in nb.prange(out.shape[0]):
        for a in range(out.shape[1]):
            out[w, a] = altitude_value(position, params, w, a)


class Altitude(RewardTerm):
    @dataclass
    class Params:
        height: float = 1.5  # desired flight height, m

        def __post_init__(self) -> None:
            require(self.height > 0, "height", self.height, "must be positive (m)")

    def fused(self) -> FusedTerm:
        return FusedTerm(altitude_value, ("position", "params"), (self.params.height,))

    def compute(self, ctx: StepContext, out: np.ndarray) -> None:
        _altitude_kernel(ctx.position, np.array([self.params.height]), out)

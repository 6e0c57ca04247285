"""Velocity penalty (eq. 4.9): zero inside a speed band, growing exponentially outside it.

The lower edge keeps the swarm from settling into hovering; the upper edge bounds the
speeds the policy has to explore.
"""

from __future__ import annotations

from dataclasses import dataclass

import numba as nb
import numpy as np

from swarmkit.core.errors import require
from swarmkit.core.registry import REWARDS
from swarmkit.core.reward import FusedTerm, RewardTerm, StepContext


@nb.njit(cache=True, inline="always")
def velocity_value(velocity, v_min, v_max, low_base, high_base, cap, w, a):
    """eq. 4.9 for agent ``a`` of world ``w`` (unweighted)."""
    v0 = velocity[w, a, 0]
    v1 = velocity[w, a, 1]
    v2 = velocity[w, a, 2]
    speed = np.sqrt(v0 * v0 + v1 * v1 + v2 * v2)
    # eq. 4.9 read as r * (20^(v_min - |v|) - 1): the printed r * 20^(...) - 1 would jump
    # at both band edges and turn positive for small r.
    if speed < v_min:
        value = low_base ** (v_min - speed) - 1.0
    elif speed > v_max:
        value = high_base ** (speed - v_max) - 1.0
    else:
        value = 0.0
    # The exponential grows without bound (10^3.5 at 5 m/s): past the cap, ending the
    # episode by crashing would pay better than slowing down.
    return cap if value > cap else value


@nb.njit(cache=True, inline="always")
def _velocity_fused(velocity, params, w, a):
    return velocity_value(velocity, params[0], params[1], params[2], params[3], params[4], w, a)


@nb.njit(cache=True, parallel=True)
def _velocity_kernel(velocity, v_min, v_max, low_base, high_base, cap, out):
    for w in nb.prange(out.shape[0]):
        for a in range(out.shape[1]):
            out[w, a] = velocity_value(velocity, v_min, v_max, low_base, high_base, cap, w, a)


@REWARDS.register("velocity")
class Velocity(RewardTerm):
    """``20^(v_min - |v|) - 1`` below the band, ``10^(|v| - v_max) - 1`` above, else 0 (>= 0)."""

    @dataclass
    class Params:
        v_min: float = 0.2  # lower edge of the penalty-free speed band, m/s (thesis value)
        v_max: float = 1.5  # upper edge of the penalty-free speed band, m/s (thesis value)
        low_base: float = 20.0  # base of the penalty below v_min, dimensionless (20 in eq. 4.9)
        high_base: float = 10.0  # base of the penalty above v_max, dimensionless (10 in eq. 4.9)
        cap: float | None = None  # upper bound on the unweighted penalty, -; null: none (eq. 4.9)

        def __post_init__(self) -> None:
            require(self.v_min >= 0.0, "v_min", self.v_min, "a speed >= 0 m/s")
            require(self.v_max > self.v_min, "v_max", self.v_max, f"a speed > v_min={self.v_min}")
            # A base <= 1 would make the penalty shrink (or vanish) further from the band.
            require(self.low_base > 1.0, "low_base", self.low_base, "a number > 1")
            require(self.high_base > 1.0, "high_base", self.high_base, "a number > 1")
            require(self.cap is None or self.cap > 0, "cap", self.cap, "a positive number or null")

    def fused(self) -> FusedTerm:
        p = self.params
        cap = np.inf if p.cap is None else float(p.cap)
        return FusedTerm(
            _velocity_fused,
            ("velocity", "params"),
            (p.v_min, p.v_max, p.low_base, p.high_base, cap),
        )

    def compute(self, ctx: StepContext, out: np.ndarray) -> None:
        p = self.params
        cap = np.inf if p.cap is None else p.cap
        _velocity_kernel(ctx.velocity, p.v_min, p.v_max, p.low_base, p.high_base, cap, out)

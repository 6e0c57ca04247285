"""Separation penalty (eq. 4.11, Boids): grows linearly as a neighbour comes closer than d_s.

Distances shrink vertical offsets so that flying stacked above a neighbour, which the
simulator cannot punish through downwash, counts as being close.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numba as nb
import numpy as np

from swarmkit.core.errors import ParamError, require
from swarmkit.core.registry import REWARDS
from swarmkit.core.reward import FusedTerm, RewardTerm, StepContext


@nb.njit(cache=True, inline="always")
def separation_value(position, distance, clearance, vertical_scale, w, j):
    """eq. 4.11 for agent ``j`` of world ``w`` (unweighted)."""
    inv_span = 1.0 / (distance - clearance)
    total = 0.0
    for i in range(position.shape[1]):
        if i == j:
            continue
        dx = position[w, i, 0] - position[w, j, 0]
        dy = position[w, i, 1] - position[w, j, 1]
        dz = (position[w, i, 2] - position[w, j, 2]) * vertical_scale
        # eq. 4.11's norm sqrt([1 1 1/4] . dp) read as sqrt(dx^2 + dy^2 + dz^2 / 4).
        d = np.sqrt(dx * dx + dy * dy + dz * dz)
        if d < distance:
            # eq. 4.11 without r_psi_s: 1 at the clearance c, 0 at d_s.
            total += (distance - d) * inv_span
    return total


@nb.njit(cache=True, inline="always")
def _separation_fused(position, params, w, j):
    return separation_value(position, params[0], params[1], params[2], w, j)


@nb.njit(cache=True, parallel=True)
def _separation_kernel(position, distance, clearance, vertical_scale, out):
    for w in nb.prange(position.shape[0]):
        for j in range(position.shape[1]):
            out[w, j] = separation_value(position, distance, clearance, vertical_scale, w, j)


@REWARDS.register("separation")
class Separation(RewardTerm):
    """Sum over neighbours closer than d_s of ``(d_s - d) / (d_s - c)`` (>= 0)."""

    @dataclass
    class Params:
        distance: float = 1.5  # d_psi_s, range at which the penalty starts, m
        clearance: float | None = None  # c, range where it reaches 1, m; null: 2 x agent_radius
        vertical_scale: float = 0.5  # factor on vertical offsets, 1 (0.5 = the 1/4 on dz^2)

        def __post_init__(self) -> None:
            require(self.distance > 0.0, "distance", self.distance, "a distance > 0 m")
            if self.clearance is not None:
                require(self.clearance >= 0.0, "clearance", self.clearance, "a distance >= 0 m")
                require(
                    self.distance > self.clearance,
                    "distance",
                    self.distance,
                    f"a distance > clearance={self.clearance} m (eq. 4.11 needs d_s > c)",
                )
            scale = self.vertical_scale
            require(scale > 0.0, "vertical_scale", scale, "a number > 0")

    def __init__(self, params: Params, **context: Any) -> None:
        super().__init__(params, **context)
        # Two agents collide when their centres are 2 r apart (eq. 4.1), so that is where
        # the penalty reaches its full value unless a clearance is configured.
        self.clearance = (
            2.0 * self.agent_radius if params.clearance is None else float(params.clearance)
        )
        if params.distance <= self.clearance:
            raise ParamError(
                "distance",
                params.distance,
                f"a distance > the clearance c = 2 x agent_radius = {self.clearance:g} m "
                "(eq. 4.11 needs d_s > c)",
            )

    def fused(self) -> FusedTerm:
        p = self.params
        return FusedTerm(
            _separation_fused,
            ("position", "params"),
            (p.distance, self.clearance, p.vertical_scale),
        )

    def compute(self, ctx: StepContext, out: np.ndarray) -> None:
        p = self.params
        _separation_kernel(ctx.position, p.distance, self.clearance, p.vertical_scale, out)

"""Obstacle-avoidance penalty: near an obstacle (eq. 4.7, ESDF) or closing in on one (eq. 4.8).

``variant: esdf`` reads the signed distance field, as the full-state policy does;
``variant: lidar`` uses only what the LiDAR saw, as the vision-based policy does.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Literal

import numba as nb
import numpy as np

from swarmkit.core.errors import ParamError, require
from swarmkit.core.registry import REWARDS
from swarmkit.core.reward import FusedTerm, RewardTerm, StepContext


@nb.njit(cache=True, inline="always")
def esdf_value(esdf, distance, w, a):
    """eq. 4.7 for agent ``a`` of world ``w`` (unweighted)."""
    # The ESDF is measured from the agent's centre, so contact happens at esdf =
    # agent_radius and the penalty keeps growing inside an obstacle.
    return max(0.0, distance - esdf[w, a])


@nb.njit(cache=True, inline="always")
def lidar_value(sector_points, velocity, w, a):
    """eq. 4.8 for agent ``a`` of world ``w`` (unweighted)."""
    total = 0.0
    for s in range(sector_points.shape[2]):
        p0 = sector_points[w, a, s, 0]
        p1 = sector_points[w, a, s, 1]
        p2 = sector_points[w, a, s, 2]
        # A sector without a return (NaN or inf from the sensor) has nothing to avoid; a
        # zero vector contributes 0 on its own.
        if not (np.isfinite(p0) and np.isfinite(p1) and np.isfinite(p2)):
            continue
        closing = p0 * velocity[w, a, 0] + p1 * velocity[w, a, 1] + p2 * velocity[w, a, 2]
        # Only points the agent moves toward count, weighted most near 1 m.
        if closing > 0.0:
            total += closing / (1.0 + p0 * p0 + p1 * p1 + p2 * p2)
    return total


@nb.njit(cache=True, parallel=True)
def _esdf_kernel(esdf, distance, out):
    for w in nb.prange(out.shape[0]):
        for a in range(out.shape[1]):
            out[w, a] = esdf_value(esdf, distance, w, a)


@nb.njit(cache=True, inline="always")
def _esdf_fused(esdf, params, w, a):
    return esdf_value(esdf, params[0], w, a)


@nb.njit(cache=True, parallel=True)
def _lidar_kernel(sector_points, velocity, out):
    for w in nb.prange(out.shape[0]):
        for a in range(out.shape[1]):
            out[w, a] = lidar_value(sector_points, velocity, w, a)


@REWARDS.register("obstacle_avoidance")
class ObstacleAvoidance(RewardTerm):
    """``max(0, d_sep - esdf)`` (m) or ``sum_i max(0, p_i . v / (1 + |p_i|^2))`` (>= 0)."""

    @dataclass
    class Params:
        variant: Literal["esdf", "lidar"] = "esdf"  # eq. 4.7 (esdf) or eq. 4.8 (lidar), -
        distance: float = 1.0  # d_obst_sep of eq. 4.7, centre distance where it starts, m

        def __post_init__(self) -> None:
            require(self.distance > 0.0, "distance", self.distance, "a distance > 0 m")

    def __init__(self, params: Params, **context: Any) -> None:
        super().__init__(params, **context)
        # `in dir()` rather than hasattr: a property that is only filled after the first
        # step must not be evaluated here.
        if params.variant == "lidar" and "sector_points" not in dir(self.sensor):
            raise ParamError(
                "variant",
                params.variant,
                f"the lidar variant of obstacle_avoidance (eq. 4.8) needs a sensor with "
                f"sector_points, got {type(self.sensor).__name__}; use sensor=lidar, "
                "or variant=esdf with a full-state sensor",
            )

    def fused(self) -> FusedTerm:
        if self.params.variant == "esdf":
            return FusedTerm(_esdf_fused, ("esdf", "params"), (float(self.params.distance),))
        return FusedTerm(lidar_value, ("extra", "velocity"), extra=self.sector_points)

    def sector_points(self, ctx: StepContext) -> np.ndarray:
        """The LiDAR's closest point per sector (W, A, m, 3), float32, of this step's sensor."""
        sensor = ctx.sensor if ctx.sensor is not None else self.sensor
        return np.asarray(sensor.sector_points, dtype=np.float32)

    def compute(self, ctx: StepContext, out: np.ndarray) -> None:
        if self.params.variant == "esdf":
            _esdf_kernel(ctx.esdf, self.params.distance, out)
            return
        _lidar_kernel(self.sector_points(ctx), ctx.velocity, out)

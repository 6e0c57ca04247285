"""The reward manager: builds the configured terms, weights and sums them.

The ``reward`` config is a mapping ``{term name: {weight, term?, **params}}``; the
plugin defaults to the term's name (``term:`` picks another). Zero weights are skipped.
Each step's weighted value of every term is kept so training can log its mean as
``reward/<term>``. When every term's class defines both ``compute`` and ``fused`` (the
built-in ones do), all are computed, weighed and summed in one pass
(:mod:`swarmkit.rewards.fused`), with the same values.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import numba as nb
import numpy as np

from swarmkit.core.errors import ConfigError
from swarmkit.core.registry import REWARDS


class RewardManager:
    def __init__(self, cfg: Mapping[str, Any], **context: Any) -> None:
        self.names: list[str] = []
        self.weights: list[float] = []
        self.terms: list[Any] = []
        for name, entry in cfg.items():
            where = f"reward.{name}"
            if not isinstance(entry, Mapping):
                raise ConfigError(
                    f"{where}={entry!r}: expected a mapping with `weight` and the term's parameters"
                )
            entry = dict(entry)
            if "weight" not in entry:
                raise ConfigError(f"{where}.weight: required parameter is missing")
            weight = entry.pop("weight")
            if isinstance(weight, bool) or not isinstance(weight, (int, float)):
                raise ConfigError(f"{where}.weight={weight!r}: expected a number")
            plugin = str(entry.pop("term", name))
            term = REWARDS.build(plugin, entry, where, **context)
            if weight == 0:
                continue
            self.names.append(str(name))
            self.weights.append(float(weight))
            self.terms.append(term)
        self._weights = np.array(self.weights, dtype=np.float64)
        self._values: np.ndarray | None = None
        self._points_from: Any = None
        self._fused = self._fused_plan()
        self._no_points = np.zeros((1, 1, 1, 3), dtype=np.float32)

    def _fused_plan(self) -> tuple[np.ndarray, np.ndarray] | None:
        """Codes and parameters of the fused pass, or None when a term cannot take part."""
        from swarmkit.rewards.base import FusedKind

        plans = []
        for term in self.terms:
            # Only a class that defines both: a subclass that overrides compute but
            # inherits fused would otherwise be scored by its parent's formula.
            own = vars(type(term))
            plan = term.fused() if "fused" in own and "compute" in own else None
            if plan is None:
                return None
            plans.append(plan)
        if not plans:
            return None
        kinds = np.array([k for k, _ in plans], dtype=np.int64)
        params = np.zeros((len(plans), FusedKind.MAX_PARAMS))
        for i, (_, values) in enumerate(plans):
            params[i, : len(values)] = values
        # The LiDAR variant of obstacle avoidance reads its sensor's sector points.
        self._points_from = next(
            (t for t, k in zip(self.terms, kinds) if k == FusedKind.OBSTACLE_LIDAR), None
        )
        return kinds, params

    @property
    def fused(self) -> bool:
        """Whether the terms are computed in one fused pass."""
        return self._fused is not None

    def compute(self, ctx: Any, out: np.ndarray) -> None:
        """Write the weighted sum of all terms into ``out`` (W, A)."""
        if self._values is None or self._values.shape[1:] != out.shape:
            self._values = np.zeros((len(self.terms), *out.shape))
        if self._fused is not None:
            self._compute_fused(ctx, out)
            return
        for term, values in zip(self.terms, self._values):
            term.compute(ctx, values)
        _weigh_and_sum(self._values, self._weights, out)

    def _compute_fused(self, ctx: Any, out: np.ndarray) -> None:
        from swarmkit.rewards.fused import fused_rewards

        points = self._no_points
        if self._points_from is not None:
            points = self._points_from.sector_points(ctx)
        kinds, params = self._fused
        fused_rewards(
            kinds,
            params,
            self._weights,
            ctx.position,
            ctx.prev_position,
            ctx.velocity,
            ctx.omega,
            ctx.target,
            ctx.target_radius,
            ctx.active,
            ctx.passed,
            ctx.pass_point,
            ctx.collided,
            ctx.esdf,
            points,
            self._values,
            out,
        )

    def last_terms(self) -> dict[str, np.ndarray]:
        """The weighted value of each term in the last step, (W, A) arrays."""
        if self._values is None:
            return {}
        return {n: self._values[i] for i, n in enumerate(self.names)}


@nb.njit(cache=True, parallel=True)
def _weigh_and_sum(values, weights, out):
    """``values[i] *= weights[i]`` for every term, and ``out`` = their sum, in one pass.

    Terms are added in their configured order, as a running sum would.
    """
    n_worlds, n_agents = out.shape
    for w in nb.prange(n_worlds):
        for a in range(n_agents):
            total = 0.0
            for i in range(weights.shape[0]):
                v = values[i, w, a] * weights[i]
                values[i, w, a] = v
                total += v
            out[w, a] = total

"""The reward manager: builds the configured terms, weights and sums them.

The ``reward`` config is a mapping ``{term name: {weight, term?, **params}}``; the
plugin defaults to the term's name (``term:`` picks another). Zero weights are skipped.
Each step's weighted value of every term is kept so training can log its mean as
``reward/<term>``.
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

    def compute(self, ctx: Any, out: np.ndarray) -> None:
        """Write the weighted sum of all terms into ``out`` (W, A)."""
        if self._values is None or self._values.shape[1:] != out.shape:
            self._values = np.zeros((len(self.terms), *out.shape))
        for term, values in zip(self.terms, self._values):
            term.compute(ctx, values)
        _weigh_and_sum(self._values, self._weights, out)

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

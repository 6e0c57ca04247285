"""The reward manager: builds the configured terms, weights and sums them.

The ``reward`` config is a mapping ``{term name: {weight, term?, **params}}``; the
plugin defaults to the term's name (``term:`` picks another). Zero weights are skipped.
Each step's weighted value of every term is kept so training can log its mean as
``reward/<term>``. Terms whose class defines both ``compute`` and ``fused`` (the built-in
ones do) are computed, weighed and summed in one pass (:mod:`swarmkit.core.fused`), with
the same values; the others are computed beside it.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import numba as nb
import numpy as np

from swarmkit.core.errors import ConfigError
from swarmkit.core.fused import build_kernel
from swarmkit.core.registry import REWARDS
from swarmkit.core.reward import FUSED_INPUTS, FusedTerm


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
        self._plan_fused()

    def _plan_fused(self) -> None:
        """Split the terms into those of the fused pass and those computed on their own."""
        fused: list[tuple[int, FusedTerm]] = []
        for slot, term in enumerate(self.terms):
            # Only a class that defines both: a subclass that overrides compute but
            # inherits fused would otherwise be scored by its parent's formula.
            own = vars(type(term))
            plan = term.fused() if "fused" in own and "compute" in own else None
            if plan is not None:
                if not isinstance(plan, FusedTerm):
                    raise ConfigError(
                        f"reward.{self.names[slot]}: fused() returned {plan!r}; it must "
                        "return a swarmkit.core.reward.FusedTerm or None"
                    )
                fused.append((slot, plan))
        self._fused_slots = [slot for slot, _ in fused]
        self._fused_terms = [plan for _, plan in fused]
        self._alone = [slot for slot in range(len(self.terms)) if slot not in self._fused_slots]
        self._kernel = None
        self._fused_params = np.zeros((len(fused), 1))
        if fused:
            width = max(1, *(len(plan.params) for plan in self._fused_terms))
            self._fused_params = np.zeros((len(fused), width))
            for t, plan in enumerate(self._fused_terms):
                self._fused_params[t, : len(plan.params)] = plan.params
            self._kernel = build_kernel(self._fused_terms, self._fused_slots, not self._alone)
        self._alone_mask = np.zeros(len(self.terms), dtype=np.bool_)
        self._alone_mask[self._alone] = True

    @property
    def fused(self) -> bool:
        """Whether every term is computed in the one fused pass."""
        return self._kernel is not None and not self._alone

    @property
    def fused_names(self) -> list[str]:
        """The terms that the fused pass computes, in their configured order."""
        return [self.names[slot] for slot in self._fused_slots]

    def compute(self, ctx: Any, out: np.ndarray, fused: bool = True) -> None:
        """Write the weighted sum of all terms into ``out`` (W, A).

        ``fused=False`` computes every term on its own (``compute``), which gives the same
        bits; it is there to check that.
        """
        if self._values is None or self._values.shape[1:] != out.shape:
            self._values = np.zeros((len(self.terms), *out.shape))
        values = self._values
        if not fused or self._kernel is None:
            for term, v in zip(self.terms, values):
                term.compute(ctx, v)
            _weigh_and_sum(values, self._weights, np.ones(len(self.terms), np.bool_), out)
            return
        extras = [plan.extra(ctx) for plan in self._fused_terms if plan.extra is not None]
        inputs = [getattr(ctx, name) for name in FUSED_INPUTS]
        self._kernel(self._weights, self._fused_params, *inputs, *extras, values, out)
        if self._alone:
            for slot in self._alone:
                self.terms[slot].compute(ctx, values[slot])
            _weigh_and_sum(values, self._weights, self._alone_mask, out)

    def last_terms(self) -> dict[str, np.ndarray]:
        """The weighted value of each term in the last step, (W, A) arrays."""
        if self._values is None:
            return {}
        return {n: self._values[i] for i, n in enumerate(self.names)}


@nb.njit(cache=True, parallel=True)
def _weigh_and_sum(values, weights, weigh, out):
    """``values[i] *= weights[i]`` for the terms where ``weigh[i]``, and ``out`` = the sum
    of every term, in one pass.

    Terms are added in their configured order, as a running sum would.
    """
    n_worlds, n_agents = out.shape
    for w in nb.prange(n_worlds):
        for a in range(n_agents):
            total = 0.0
            for i in range(weights.shape[0]):
                v = values[i, w, a]
                if weigh[i]:
                    v = v * weights[i]
                    values[i, w, a] = v
                total += v
            out[w, a] = total

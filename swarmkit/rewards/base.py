"""Numba kernels that several built-in reward terms share.

The reward-term contract (``RewardTerm``, ``StepContext``, ``FusedTerm``) lives in
:mod:`swarmkit.core.reward` and is re-exported here.
"""

from __future__ import annotations

import numba as nb
import numpy as np

from swarmkit.core.reward import FusedTerm, RewardTerm, StepContext

__all__ = ["FusedTerm", "RewardTerm", "StepContext"]


# -- kernels shared by several terms ---------------------------------------------------


@nb.njit(cache=True, inline="always")
def deviation_value(x, s0, s1, s2, inv, w, j):
    """``|x[w, j] - (s - x[w, j]) * inv|``: agent ``j`` against the mean of the others,
    given the sum ``s`` of ``x`` over the world's agents and ``inv = 1 / (n - 1)``."""
    d0 = x[w, j, 0] - (s0 - x[w, j, 0]) * inv
    d1 = x[w, j, 1] - (s1 - x[w, j, 1]) * inv
    d2 = x[w, j, 2] - (s2 - x[w, j, 2]) * inv
    return np.sqrt(d0 * d0 + d1 * d1 + d2 * d2)


@nb.njit(cache=True, parallel=True)
def _deviation_from_others_mean(x: np.ndarray, out: np.ndarray) -> None:
    """``out[w, j] = |x[w, j] - mean over i != j of x[w, i]|``; 0 when alone (eqs. 4.12, 4.13)."""
    n_worlds, n_agents = x.shape[0], x.shape[1]
    for w in nb.prange(n_worlds):
        if n_agents < 2:
            for j in range(n_agents):
                out[w, j] = 0.0
            continue
        # The others' mean is (sum - own) / (n - 1): one pass instead of n - 1 per agent.
        s0 = 0.0
        s1 = 0.0
        s2 = 0.0
        for i in range(n_agents):
            s0 += x[w, i, 0]
            s1 += x[w, i, 1]
            s2 += x[w, i, 2]
        inv = 1.0 / (n_agents - 1)
        for j in range(n_agents):
            out[w, j] = deviation_value(x, s0, s1, s2, inv, w, j)

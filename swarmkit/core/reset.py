"""The reset strategy contract.

A strategy is built as ``cls(params, env=env)`` once the env's arrays exist. The env
calls ``reset(worlds)`` to start new episodes in those worlds (it has already drawn
their per-episode dynamics parameters and zeroes their step counts afterwards) and
``after_step(passed, reason)`` after every step, before finished worlds are reset;
``counts()`` names what it did for the training's logs.
Strategies write ``env.state[worlds]`` and ``env.wp_index[worlds]``; the start of the
track is ``env.start_swarms(worlds)``. Random draws come from ``env.rng``.
"""

from __future__ import annotations

from typing import Any

import numpy as np


class ResetStrategy:
    def __init__(self, params: Any, env: Any) -> None:
        self.params = params
        self.env = env

    def reset(self, worlds: np.ndarray) -> None:
        self.env.start_swarms(worlds)

    def after_step(self, passed: np.ndarray, reason: np.ndarray) -> None:
        """Called every step with who passed a waypoint and each world's end reason."""

    def clear(self) -> None:
        """Forget anything learned from earlier episodes (called when the env is reseeded)."""

    def counts(self) -> dict[str, int]:
        """Running counts of the episodes this strategy started in a way of its own, by
        name (training logs each as ``episodes/<name>``, a fraction of the episodes)."""
        return {}

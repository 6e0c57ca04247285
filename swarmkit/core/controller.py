"""The controller contract: a hand-written policy flown through the env.

A controller is built as ``cls(params, env=env)`` and returns, from ``act(obs)``, one
action per agent ``(n_worlds * n_agents, action_dim)`` in [-1, 1], exactly what a
learned policy returns from the same observations. Controllers that need a desired
acceleration turned into the vehicle's action use ``env.dynamics.acceleration_to_action``.
"""

from __future__ import annotations

from typing import Any

import numpy as np


class Controller:
    # True when ``act`` reads the env's state alone and keeps no memory of earlier calls
    # but caches (the planner): such a controller may be asked for actions at some steps
    # only, as an imitation teacher labelling every few steps is. Onboard controllers
    # (boids, pacnav) integrate odometry and neighbour tracks from every observation.
    stateless: bool = False

    def __init__(self, params: Any, env: Any) -> None:
        self.params = params
        self.env = env

    def act(self, obs: np.ndarray) -> np.ndarray:  # pragma: no cover - interface
        raise NotImplementedError

    def predict(self, obs: np.ndarray, state=None, episode_start=None, deterministic=True):
        """Stable-Baselines3's ``predict`` signature, so evaluation treats both alike."""
        return self.act(obs), None

"""Point-mass dynamics: a double integrator driven by bounded world-frame accelerations.

A cheap stand-in for the quadrotor when a study is about swarm behaviour rather than
flight control; it shares the common 13-entry state so every sensor and reward works.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numba as nb
import numpy as np

from swarmkit.core.dynamics import KINEMATIC_DIM, Dynamics
from swarmkit.core.errors import require
from swarmkit.core.registry import DYNAMICS
from swarmkit.dynamics.base import yaw_quaternion


@dataclass
class PointMassParams:
    """Point-mass parameters."""

    accel_max: float = 5.0  # m/s^2, net acceleration per axis at action +-1 (gravity compensated)
    drag: float = 0.0  # 1/s, linear drag rate: the acceleration -drag * v adds to the command
    drag_std_scale: float = 0.0  # -, std of the per-episode drag draw, relative to `drag`

    def __post_init__(self) -> None:
        require(self.accel_max > 0.0, "accel_max", self.accel_max, "must be positive (m/s^2)")
        require(self.drag >= 0.0, "drag", self.drag, "must be >= 0 (1/s)")
        require(self.drag_std_scale >= 0.0, "drag_std_scale", self.drag_std_scale, "must be >= 0")


@nb.njit(cache=True)
def _phi(x):
    """(1 - e^-x) / x and (x - 1 + e^-x) / x^2, the exact-integration weights of a linear drag."""
    if x < 1e-3:
        # Series: the closed forms cancel catastrophically for small x; the truncation
        # errors here are below x^4 / 120 < 1e-14.
        return (
            1.0 - x / 2.0 + x * x / 6.0 - x * x * x / 24.0,
            0.5 - x / 6.0 + x * x / 24.0 - x * x * x / 120.0,
        )
    e = -math.expm1(-x)
    return e / x, (x - e) / (x * x)


@nb.njit(cache=True, parallel=True)
def _step_kernel(state, action, drag, accel_max, dt):
    for i in nb.prange(state.shape[0]):
        x = state[i]
        phi1, phi2 = _phi(drag[i, 0] * dt)
        decay = math.exp(-drag[i, 0] * dt)
        for a in range(3):
            acc = min(max(action[i, a], -1.0), 1.0) * accel_max
            v = x[3 + a]
            # Exact solution of p'' = acc - drag p' over dt with acc held constant.
            x[a] += v * dt * phi1 + acc * dt * dt * phi2
            x[3 + a] = v * decay + acc * dt * phi1


@DYNAMICS.register("point_mass")
class PointMass(Dynamics):
    """Double integrator: action (3,) in [-1, 1] times accel_max is the net world-frame
    acceleration (m/s^2, per-axis box). The attitude stays at the initial heading and the
    body rates stay zero. Episode parameters (1,): the drag rate, 1/s.
    """

    Params = PointMassParams
    state_dim = KINEMATIC_DIM
    action_dim = 3
    n_episode_params = 1

    def __init__(self, params: PointMassParams, *, dt: float, **context: Any) -> None:
        super().__init__(params, dt=dt, **context)

    def sample_episode_params(self, rng: np.random.Generator, n: int) -> np.ndarray:
        p = self.params
        draw = rng.normal(p.drag, p.drag_std_scale * p.drag, size=(n, 1))
        return np.maximum(draw, 0.0)

    def default_episode_params(self, n: int) -> np.ndarray:
        return np.full((n, 1), self.params.drag)

    def initial_state(self, positions: np.ndarray, yaw: np.ndarray) -> np.ndarray:
        pos = np.asarray(positions, dtype=np.float64).reshape(-1, 3)
        state = np.zeros((pos.shape[0], self.state_dim))
        state[:, 0:3] = pos
        state[:, 6:10] = yaw_quaternion(np.broadcast_to(yaw, pos.shape[0]))
        return state

    def step(self, state: np.ndarray, action: np.ndarray, episode_params: np.ndarray) -> None:
        self._check_step_arrays(state, action, episode_params)
        _step_kernel(state, action, episode_params, self.params.accel_max, self.dt)

    def hover_action(self) -> np.ndarray:
        return np.zeros(3)

    def acceleration_to_action(
        self, state: np.ndarray, acc_des: np.ndarray, yaw_des: np.ndarray
    ) -> np.ndarray:
        """The normalized command for ``acc_des``, adding the nominal drag back so the net
        acceleration is ``acc_des``; the heading is fixed, so ``yaw_des`` is ignored."""
        x = np.asarray(state, dtype=np.float64).reshape(-1, self.state_dim)
        acc = np.asarray(acc_des, dtype=np.float64).reshape(-1, 3)
        command = acc + self.params.drag * x[:, 3:6]
        return np.clip(command / self.params.accel_max, -1.0, 1.0)

"""The dynamics contract: what every dynamics plugin fulfils, and the state layout all share.

Sensors, rewards and the env read only the first 13 entries of a dynamics state, so any
model that fills them in the common layout can replace any other by a config change.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from typing import Any, ClassVar

import numba as nb
import numpy as np

from swarmkit.core.errors import ParamError

# The common kinematic state, first 13 entries of every dynamics state (thesis section 3.3).
POSITION = slice(0, 3)  # p, world frame, m
VELOCITY = slice(3, 6)  # v, world frame, m/s
QUATERNION = slice(6, 10)  # q = (w, x, y, z), unit, rotates body vectors into the world frame
BODY_RATES = slice(10, 13)  # omega, body frame, rad/s
KINEMATIC_DIM = 13


@nb.njit(cache=True, inline="always")
def yaw_of(qw, qx, qy, qz):
    """Heading of the body x axis projected on the world xy plane, rad."""
    return np.arctan2(2.0 * (qw * qz + qx * qy), 1.0 - 2.0 * (qy * qy + qz * qz))


class Dynamics(ABC):
    """Base class of dynamics plugins: the equations of motion of one kind of agent.

    A plugin registers with ``@DYNAMICS.register("name")``, has a nested dataclass
    ``Params`` (validated in its ``__post_init__`` with :func:`swarmkit.core.errors.require`)
    and is built by the registry as ``cls(params, dt=...)``, ``dt`` being the control step
    in seconds. Further keyword context from the env is accepted and ignored.

    All arrays are batched over a flat first axis of ``n = n_worlds * n_agents`` agents
    and are C-contiguous float64.

    State, ``(n, state_dim)`` with ``state_dim >= 13``: entries 0..12 are
    ``[p (3) world m, v (3) world m/s, q (4) unit quaternion w, x, y, z body -> world,
    omega (3) body rad/s]`` (see :data:`POSITION` ...). Model-specific entries follow
    (rotor speeds, controller memory ...): everything ``step`` depends on lives in the
    state array, so copying it saves the agent and writing it back restores the agent.

    Actions, ``(n, action_dim)``, arrive already clipped to ``[-1, 1]``.

    Episode parameters, ``(n, n_episode_params)``: per-agent physical parameters drawn
    at each episode reset (drag coefficients ...). ``sample_episode_params`` draws them
    from the generator it is given; ``default_episode_params`` gives the nominal values.

    ``step`` advances the state by ``dt`` in place with a parallel Numba kernel; no
    Python loop over agents. ``acceleration_to_action`` is the geometric layer that
    scripted controllers and tests use to fly the model without a policy.
    """

    state_dim: ClassVar[int]
    action_dim: ClassVar[int]
    n_episode_params: ClassVar[int]
    plugin_name: ClassVar[str]

    def __init__(self, params: Any, *, dt: float, **context: Any) -> None:
        if not (np.isfinite(dt) and dt > 0.0):
            raise ParamError("dt", dt, "the control step must be a positive number of seconds")
        self.params = params
        self.dt = float(dt)

    # -- episode parameters --------------------------------------------------------------
    @abstractmethod
    def sample_episode_params(self, rng: np.random.Generator, n: int) -> np.ndarray:
        """Per-agent parameters for a new episode, ``(n, n_episode_params)`` float64."""

    @abstractmethod
    def default_episode_params(self, n: int) -> np.ndarray:
        """The nominal (not randomized) episode parameters, ``(n, n_episode_params)``."""

    # -- state -----------------------------------------------------------------------------
    @abstractmethod
    def initial_state(self, positions: np.ndarray, yaw: np.ndarray) -> np.ndarray:
        """Agents at rest at ``positions`` (n, 3) m with heading ``yaw`` (n,) rad.

        The state is one from which :meth:`hover_action` holds the agent still.
        """

    @abstractmethod
    def step(self, state: np.ndarray, action: np.ndarray, episode_params: np.ndarray) -> None:
        """Advance ``state`` (n, state_dim) by one control step ``dt`` in place."""

    # -- actions ---------------------------------------------------------------------------
    @abstractmethod
    def hover_action(self) -> np.ndarray:
        """The action ``(action_dim,)`` that holds hover with zero body rates."""

    @abstractmethod
    def acceleration_to_action(
        self, state: np.ndarray, acc_des: np.ndarray, yaw_des: np.ndarray
    ) -> np.ndarray:
        """Action ``(n, action_dim)`` in ``[-1, 1]`` that produces the world-frame
        acceleration ``acc_des`` (n, 3) m/s^2 (gravity excluded) at heading ``yaw_des``
        (n,) rad, as far as the model can."""

    # -- helpers for subclasses --------------------------------------------------------------
    def _check_step_arrays(
        self, state: np.ndarray, action: np.ndarray, episode_params: np.ndarray
    ) -> None:
        """Refuse arrays the kernel would misread; ``state`` must be writable in place."""
        n = state.shape[0] if state.ndim == 2 else -1
        expected = (
            ("state", state, (n, self.state_dim)),
            ("action", action, (n, self.action_dim)),
            ("episode_params", episode_params, (n, self.n_episode_params)),
        )
        for name, arr, shape in expected:
            if arr.shape != shape or arr.dtype != np.float64 or not arr.flags.c_contiguous:
                raise ValueError(
                    f"{self.plugin_name}.step: {name} must be a C-contiguous float64 array of "
                    f"shape {shape}, got {arr.dtype} {arr.shape}"
                )

"""The reward-term contract: the per-step state a term reads, the class it subclasses,
and how a term joins the fused reward pass.

Terms are the components of the thesis's section 4.2.4. Each returns its unweighted
per-agent value; the env's reward manager applies the weights from ``conf/reward``.
"""

from __future__ import annotations

import abc
import dataclasses
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np


# eq=False: arrays do not compare to a single bool.
@dataclass(frozen=True, eq=False)
class StepContext:
    """Everything a reward term may read after a step, before any reset.

    Arrays are batched ``(n_worlds, n_agents, ...)``, float64 or bool, world frame, and
    read-only: a term must not write to them.
    """

    position: np.ndarray  # (W, A, 3) agent centre after the step, m
    prev_position: np.ndarray  # (W, A, 3) agent centre before the step, m
    velocity: np.ndarray  # (W, A, 3) linear velocity, m/s
    quaternion: np.ndarray  # (W, A, 4) attitude, w, x, y, z, body to world
    omega: np.ndarray  # (W, A, 3) angular velocity, rad/s, body frame
    target: np.ndarray  # (W, A, 3) waypoint each agent flew to at the start of the step, m
    target_radius: np.ndarray  # (W, A) tolerance alpha of that waypoint, m (> 0)
    active: np.ndarray  # (W, A) bool, the agent had waypoints left at the start of the step
    passed: np.ndarray  # (W, A) bool, the agent crossed its target this step (eq. 3.3)
    pass_point: np.ndarray  # (W, A, 3) where the step's segment crossed the waypoint's plane, m
    collided: np.ndarray  # (W, A) bool, hit an obstacle, another agent or the bounds this step
    esdf: np.ndarray  # (W, A) signed distance from the agent centre to the nearest obstacle, m
    sensor: Any  # the sensor object (the lidar one has sector_points (W, A, m, 3), m)
    agent_radius: float  # radius of the sphere standing for a quadrotor, m
    dt: float  # control step, s

    @property
    def n_worlds(self) -> int:
        return int(self.position.shape[0])

    @property
    def n_agents(self) -> int:
        return int(self.position.shape[1])

    @classmethod
    def from_arrays(cls, position: Any, **fields: Any) -> StepContext:
        """A context from a few arrays, the rest filled with neutral values.

        Meant for tests and examples: ``position`` fixes (W, A); every other array field
        given is broadcast to its shape. Omitted fields mean an agent that hovers at its
        previous position, active, not passing, not colliding, far from obstacles.
        """
        pos = np.array(position, dtype=np.float64)
        if pos.ndim != 3 or pos.shape[2] != 3:
            raise ValueError(f"position must have shape (W, A, 3), got {pos.shape}")
        w, a = pos.shape[:2]
        identity = np.zeros((w, a, 4))
        identity[..., 0] = 1.0
        defaults: dict[str, Any] = {
            "prev_position": pos,
            "velocity": np.zeros((w, a, 3)),
            "quaternion": identity,
            "omega": np.zeros((w, a, 3)),
            "target": pos,
            "target_radius": np.ones((w, a)),
            "active": np.ones((w, a), dtype=bool),
            "passed": np.zeros((w, a), dtype=bool),
            "pass_point": pos,
            "collided": np.zeros((w, a), dtype=bool),
            "esdf": np.full((w, a), 1e3),
            "sensor": None,
            "agent_radius": 0.3,
            "dt": 0.02,
        }
        unknown = set(fields) - set(defaults)
        if unknown:
            raise TypeError(f"unknown StepContext fields: {', '.join(sorted(unknown))}")
        values: dict[str, Any] = {"position": pos}
        for name, default in defaults.items():
            value = fields.get(name, default)
            if isinstance(default, np.ndarray):
                value = np.broadcast_to(np.asarray(value, dtype=default.dtype), default.shape)
                value = np.ascontiguousarray(value)
                value.flags.writeable = False
            values[name] = value
        values["position"] = np.ascontiguousarray(pos)
        values["position"].flags.writeable = False
        return cls(**values)


class RewardTerm(abc.ABC):
    """One reward component, computed for every agent of every world at once.

    Contract for plugin authors:

    * Register the subclass with ``@REWARDS.register("<name>")``; the name is what
      ``conf/reward/*.yaml`` uses as a key (or as ``term:`` under another key).
    * Nest a ``@dataclass class Params`` holding the term's own parameters, each with
      a one-line comment giving its unit, checked in ``__post_init__`` with
      ``require(cond, "field", value, "allowed ...")``. ``weight`` is not a parameter:
      the reward manager owns it, multiplies by it, skips zero weights and logs the
      mean weighted value as ``reward/<name>``.
    * The registry builds the term as ``cls(params, world=..., sensor=..., n_agents=...,
      agent_radius=..., dt=...)``. Checks that need this context (a sensor the term
      depends on, a distance that must exceed the agents' clearance) belong in
      ``__init__`` and raise ``ParamError``, which the registry reports as a
      ``ConfigError`` naming ``reward.<name>.<field>``.
    * ``compute(ctx, out)`` writes the UNWEIGHTED value of every agent into ``out``
      (float64, shape (W, A)), overwriting every element, and leaves ``ctx`` untouched.
      The work is a private Numba kernel (``cache=True``, ``nb.prange`` over worlds,
      a plain loop over agents); no Python loop over worlds or agents.
    * A penalty's unweighted value is >= 0 and its weight negative, so the sign of a
      weight reads as the sign of the term's contribution.
    """

    @dataclass
    class Params:
        pass

    plugin_name: str = ""  # set by the registry

    def __init__(
        self,
        params: Any,
        *,
        world: Any = None,
        sensor: Any = None,
        n_agents: int = 1,
        agent_radius: float = 0.0,
        dt: float = 0.0,
        **context: Any,
    ) -> None:
        # Context a term does not use is accepted and ignored, so the env can pass
        # more of it later without breaking existing plugins.
        self.params = params
        self.world = world
        self.sensor = sensor
        self.n_agents = int(n_agents)
        self.agent_radius = float(agent_radius)
        self.dt = float(dt)

    @abc.abstractmethod
    def compute(self, ctx: StepContext, out: np.ndarray) -> None:
        """Write the unweighted per-agent value of this term into ``out`` (W, A)."""

    def fused(self) -> FusedTerm | None:
        """How this term joins the fused reward pass, or None to be computed on its own.

        The reward manager runs the per-agent functions of every term that returns a
        :class:`FusedTerm` in one parallel pass over the agents, and computes the others
        with ``compute`` beside it. The pass must give bit-identical values to
        ``compute``: make ``compute``'s kernel call the same per-agent function.
        """
        return None

    def __repr__(self) -> str:
        fields = ", ".join(
            f"{f.name}={getattr(self.params, f.name)!r}" for f in dataclasses.fields(self.params)
        )
        return f"{type(self).__name__}({fields})"


# The StepContext arrays a fused per-agent function may read, in the order the fused
# kernel takes them; "params" and "extra" are the term's own (see FusedTerm).
FUSED_INPUTS = (
    "position",
    "prev_position",
    "velocity",
    "quaternion",
    "omega",
    "target",
    "target_radius",
    "active",
    "passed",
    "pass_point",
    "collided",
    "esdf",
)


@dataclass(frozen=True, eq=False)
class FusedTerm:
    """A term's part in the fused reward pass: a per-agent function and what it reads.

    ``value`` is a Numba function (``@nb.njit(cache=True, inline="always")``, defined at
    the top level of an importable module so the fused kernel can be cached) called as
    ``value(*inputs, w, a)`` for agent ``a`` of world ``w``; it returns the unweighted
    value as a float. ``args`` names its inputs in order: any of :data:`FUSED_INPUTS`,
    ``"params"`` (the float64 array ``params``) or ``"extra"`` (the array that
    ``extra(ctx)`` returns before each pass, e.g. the LiDAR sector points).
    """

    value: Any  # numba dispatcher: per-agent function, unweighted value
    args: tuple[str, ...]  # its inputs before (w, a), by name
    params: tuple[float, ...] = ()  # the numbers passed where args holds "params"
    extra: Callable[[StepContext], np.ndarray] | None = None  # array passed as "extra"

    def __post_init__(self) -> None:
        allowed = {*FUSED_INPUTS, "params", "extra"}
        unknown = [a for a in self.args if a not in allowed]
        if unknown:
            raise TypeError(
                f"FusedTerm args {unknown} are not inputs of the fused pass; allowed: "
                f"{', '.join(sorted(allowed))}"
            )
        if ("extra" in self.args) != (self.extra is not None):
            raise TypeError("FusedTerm: give `extra` exactly when args holds 'extra'")
        if not hasattr(self.value, "py_func"):
            raise TypeError(
                f"FusedTerm value {self.value!r} must be a Numba function (@nb.njit)"
            )

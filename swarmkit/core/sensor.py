"""The sensor contract: what a sensor plugin provides and how the env calls it.

A sensor turns the batched swarm state into the float32 observation the policy sees
(thesis section 4.2.3). The Numba building blocks that the built-in sensors share are in
:mod:`swarmkit.sensors.base`.
"""

from __future__ import annotations

from typing import Any, NamedTuple

import numpy as np

from swarmkit.core.errors import ConfigError
from swarmkit.core.world import World, WorldBatch

# An empty noise array tells a kernel that the noise is off; one dtype and rank for
# both cases keeps a single compiled specialization.
NO_NOISE3 = np.zeros((0, 0, 0), dtype=np.float64)
NO_NOISE4 = np.zeros((0, 0, 0, 0), dtype=np.float64)


class Component(NamedTuple):
    """One block of an observation vector."""

    name: str
    size: int
    # "world", "heading" (world turned with the body's yaw), "body", a rotation
    # ("body->world", "body->heading") or "-" (scalars, e.g. ranges)
    frame: str
    unit: str
    # Entries of each relative vector the block holds, one after another: 3 (x, y, z) or
    # 2 (x, y); 0 for a block of none (ranges, a rotation, an absolute position). A
    # frame other than the world's turns these vectors and leaves the rest as they are.
    vector: int = 0


class Sensor:
    """Base class of sensor plugins.

    Contract:

    * Built by the registry as ``cls(params, world=world, n_agents=n, **context)``;
      ``params`` is the plugin's validated ``Params`` dataclass. The constructor refuses
      (``ConfigError``) a world or agent count it cannot serve.
    * ``obs_dim`` is the length of one agent's observation; ``components`` lists its
      blocks in order with their size, frame and unit; ``layout`` maps block names to
      slices of the observation vector.
    * ``observe(state, waypoint, informed, out, rng=None)`` fills ``out`` (W, A, obs_dim)
      float32 in place from ``state`` (W, A, sd) float64, whose first 13 entries per
      agent are ``[p (3) world m, v (3) world m/s, q (4) w,x,y,z body->world,
      omega (3) body rad/s]`` (further entries are model specific and ignored),
      ``waypoint`` (W, A, 3) float64, the world position of each agent's next waypoint,
      and ``informed`` (W, A) bool; uninformed agents get zeros in place of the relative
      waypoint position (PACNav's setting, section 5.2).
    * Work is done by Numba kernels parallel over worlds; the Python side only checks
      shapes and draws noise. Noise is off by default; when on, it is drawn from ``rng``
      (a ``np.random.Generator``, vectorized, outside the kernels) or, without one, from
      the sensor's own generator seeded by the ``seed`` context entry.
    * ``world`` can be replaced between episodes (``sensor.world = new_world``); the
      sensor re-checks it.
    * Per-world layouts: the simulation calls ``bind(batch)`` with its
      :class:`~swarmkit.core.world.WorldBatch`. A sensor that reads every world's own
      obstacles from it (through :meth:`layout_rows` and the batch's arrays) sets
      ``per_world = True``; others observe the shared ``world`` and are refused with
      ``world.layouts=per_world``.
    """

    plugin_name: str = "sensor"
    obs_dim: int
    components: tuple[Component, ...]
    per_world: bool = False
    worlds: WorldBatch | None = None
    _rows: np.ndarray | None = None

    def __init__(self, params: Any, *, world: World, n_agents: int, **context: Any) -> None:
        self.params = params
        self.n_agents = int(n_agents)
        if self.n_agents < 1:
            raise ConfigError(f"sensor={self.plugin_name}: n_agents={n_agents!r}: needs >= 1")
        self._rng = np.random.default_rng(context.get("seed"))
        self.world = world

    # -- world -------------------------------------------------------------------------
    @property
    def world(self) -> World:
        return self._world

    @world.setter
    def world(self, world: World) -> None:
        self.check_world(world)
        self._world = world

    def bind(self, batch: WorldBatch) -> None:
        """Observe the worlds of ``batch`` (the simulation's layouts and tracks)."""
        self.worlds = batch

    def layout_rows(self, n_worlds: int) -> np.ndarray:
        """The layout row (into the bound batch's arrays) of each world being observed.

        Row 0 for every world when unbound (the sensor's one ``world``); the rows of the
        worlds passed to :meth:`observe_worlds` while it observes them.
        """
        if self.worlds is None:
            return np.zeros(n_worlds, dtype=np.int64)
        layout = self.worlds.layout
        return layout if self._rows is None else layout[self._rows]

    def check_world(self, world: World) -> None:
        """Raise ``ConfigError`` if this sensor cannot observe ``world``."""

    # -- layout ------------------------------------------------------------------------
    @property
    def layout(self) -> dict[str, slice]:
        """Block name -> slice of the observation vector."""
        slices, start = {}, 0
        for c in self.components:
            slices[c.name] = slice(start, start + c.size)
            start += c.size
        return slices

    # -- observing ---------------------------------------------------------------------
    def observe(
        self,
        state: np.ndarray,
        waypoint: np.ndarray,
        informed: np.ndarray,
        out: np.ndarray,
        rng: np.random.Generator | None = None,
    ) -> None:
        raise NotImplementedError

    def observe_worlds(
        self,
        worlds: np.ndarray,
        state: np.ndarray,
        waypoint: np.ndarray,
        informed: np.ndarray,
        out: np.ndarray,
        rng: np.random.Generator | None = None,
    ) -> None:
        """Observe only ``worlds`` (indices) of the full arrays, writing their rows of ``out``.

        The env calls this after resets. This default gathers the worlds' rows, observes
        them and writes the result back; a sensor that keeps per-world buffers of its own
        overrides it so they keep every world's rows (see the lidar sensor).
        """
        obs = out[worlds]
        self._rows = worlds
        try:
            self.observe(state[worlds], waypoint[worlds], informed[worlds], obs, rng=rng)
        finally:
            self._rows = None
        out[worlds] = obs

    def empty(self, n_worlds: int) -> np.ndarray:
        """A zeroed observation buffer for ``n_worlds`` worlds."""
        return np.zeros((n_worlds, self.n_agents, self.obs_dim), dtype=np.float32)

    def _check(
        self, state: np.ndarray, waypoint: np.ndarray, informed: np.ndarray, out: np.ndarray
    ) -> int:
        w, a = state.shape[:2]
        if (
            state.ndim != 3
            or state.shape[2] < 13
            or state.dtype != np.float64
            or waypoint.dtype != np.float64
            or informed.dtype != np.bool_
            or a != self.n_agents
            or waypoint.shape != (w, a, 3)
            or informed.shape != (w, a)
            or out.shape != (w, a, self.obs_dim)
            or out.dtype != np.float32
        ):
            raise ValueError(
                f"sensor {self.plugin_name}: expected float64 state (W, {self.n_agents}, >=13), "
                f"float64 waypoint (W, {self.n_agents}, 3), bool informed (W, {self.n_agents}) "
                f"and float32 out (W, {self.n_agents}, {self.obs_dim}); got {state.dtype} "
                f"{state.shape}, {waypoint.dtype} {waypoint.shape}, {informed.dtype} "
                f"{informed.shape}, {out.dtype} {out.shape}"
            )
        return w

    def _generator(self, rng: np.random.Generator | None) -> np.random.Generator:
        return self._rng if rng is None else rng

    def neighbour_noise(
        self, rng: np.random.Generator | None, n_worlds: int, std: float
    ) -> np.ndarray:
        """Noise on p_j - p_i for every ordered pair, (W, A, A, 3) m; empty when off."""
        if std <= 0.0 or self.n_agents < 2:
            return NO_NOISE4
        a = self.n_agents
        return self._generator(rng).normal(0.0, std, size=(n_worlds, a, a, 3))

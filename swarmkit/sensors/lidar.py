"""Vision-based observation from a 2D LiDAR (section 4.2.3), cast through the world's ESDF
or, in worlds made of columns, intersected with the columns exactly.

``S_O = [v, R(q), p_wp, p_1..p_{n-1}, d_1..d_m]``, dim 15 + 3 (n - 1) + m: the thesis
writes 18 + ..., but without p the fixed part is v (3) + R (9) + p_wp (3) = 15. The
scan's closest point per sector is kept for the obstacle avoidance reward (eq. 4.8).
With ``sector_obs: point`` the observation carries that point itself (its x and y
relative to the agent, world frame) instead of its distance: dim 15 + 3 (n - 1) + 2 m.
With ``neighbour_velocity`` the others' velocities relative to the agent's follow their
positions: 3 (n - 1) more.
"""

from __future__ import annotations

import weakref
from dataclasses import dataclass
from typing import Any, Literal

import numba as nb
import numpy as np

from swarmkit.core.errors import ConfigError, require
from swarmkit.core.registry import SENSORS
from swarmkit.core.sensor import NO_NOISE3, Component, Sensor
from swarmkit.core.world import (
    Esdf,
    World,
    WorldBatch,
    first_row_from,
    packed_columns,
    prefetch_ahead,
)
from swarmkit.sensors.base import (
    FRAMES,
    ObservationFrame,
    neighbour_count,
    neighbour_velocities,
    write_neighbours,
    write_rotation,
    write_waypoint,
    yaw_of,
)


@SENSORS.register("lidar")
class Lidar(Sensor):
    """A horizontal LiDAR that spins with the body's yaw, reduced to sector minima.

    Ray k leaves the agent's position at heading ``yaw + 2 pi k / n_rays`` (yaw of the body
    x axis, counter-clockwise seen from above). Sector s holds rays
    ``[s n_rays / m, (s + 1) n_rays / m)``, so sector 0 starts at the body's forward
    direction. Other agents are not seen by the rays (as in the thesis); their relative
    positions are part of the observation instead. After each ``observe``:

    * ``scan`` (W, A, n_rays) float32: range of every ray, m; ``max_range`` where nothing
      is hit (float32 like the observation: half the memory, 1e-6 m at 10 m).
    * ``sector_ranges`` (W, A, m) float32: closest range per sector, m (the d_j of the
      observation; the scan's own values).
    * ``sector_points`` (W, A, m, 3) float32: that closest point relative to the agent,
      world frame, m (z = 0); for a sector with no return, the point at ``max_range``
      along the sector's first ray.

    ``sector_obs`` picks what the observation says of each sector: ``range``, its ``d_j``
    (the thesis), or ``point``, the x and y of ``sector_points``: where in its 60-degree
    sector (at m = 6) the closest return lies, which eq. 4.8's penalty depends on and a
    range alone does not tell.

    ``tracer`` picks how rays find their hits: ``columns`` intersects them with the
    world's vertical columns exactly (``auto`` does so in worlds made of columns), ``esdf``
    sphere-traces them through the ESDF grid (``auto`` elsewhere: meshes).

    Of the ESDF trace: trilinear interpolation overestimates the distance to a convex
    obstacle between grid nodes (by up to ~1 cm for 0.2 m columns on a 0.1 m grid), which
    lengthens the ranges; ``surface_offset`` takes a slightly positive ESDF level as the
    surface to centre that error on zero. Once a ray's field drops below ``hit_epsilon``
    its hit is settled: by a secant step where the field falls steeply along the ray, by
    a bracketed root-find where it crossed the surface level, and a grazing ray (whose
    field dips but need not cross) steps on until it does either or clears the surface.
    Where two obstacles' distances meet (a gap between them), interpolation
    underestimates the distance instead; there the trace reads the field through a
    kink-preserving interpolation of the 4 x 4 nodes around it. In a gap narrower than
    one grid cell the grid cannot tell the gap from a surface, and a hit may lie up to
    ~2.5 cm from the true one (docs/reliability.md). With ``full_scan`` false (the default) a traced
    ray stops as soon as it cannot beat its sector's closest return: the observation,
    ``sector_ranges`` and ``sector_points`` are those of a full scan, but ``scan`` then
    holds lower bounds for such rays. Recorded flights turn ``full_scan`` on to draw
    every ray, and range noise needs every true range, so with ``range_noise_std`` > 0
    every ray is traced. The column intersection always gives every ray's true range.
    """

    @dataclass
    class Params:
        n_rays: int = 60  # count, rays per revolution (section 4.2.3)
        n_sectors: int = 6  # count, m partitions of the scan, each reduced to its minimum
        max_range: float = 10.0  # m, range reported by a ray that hits nothing
        hit_epsilon: float = 0.005  # m, field value below which a ray's hit is settled (notes)
        surface_offset: float = 0.003  # m, ESDF level taken as the surface (class notes)
        max_steps: int = 96  # count, sphere-tracing steps per ray before giving up
        full_scan: bool = False  # -, trace every ray; false: only as far as the sectors need
        tracer: Literal["auto", "esdf", "columns"] = "auto"  # -, how rays find their hits
        neighbour_order: Literal["nearest", "index"] = "nearest"  # -, order of the others
        # count, others observed (the nearest ones); null: all others. A fixed count keeps
        # the observation's size when the swarm grows; missing ones are a far point ahead.
        n_neighbours: int | None = None
        # -, also observe each listed other's velocity relative to the agent's own
        neighbour_velocity: bool = False
        sector_obs: Literal["range", "point"] = "range"  # -, what each sector adds (class notes)
        range_noise_std: float = 0.0  # m, std of Gaussian noise on each return
        neighbour_noise_std: float = 0.0  # m, std of Gaussian noise on each p_j - p_i
        # m, the observed waypoint vector is shortened to this length, its direction kept
        # (null: the whole vector): a policy trained on short segments then sees a far
        # waypoint as one at the longest distance it knows.
        waypoint_range: float | None = None
        # -, the frame of every vector of the observation: world, or heading (turned
        # about the vertical with the body's yaw; sensors.base.rotate_into_heading)
        frame: Literal["world", "heading"] = "world"

        def __post_init__(self) -> None:
            require(self.frame in FRAMES, "frame", self.frame, "allowed: " + ", ".join(FRAMES))
            r = self.waypoint_range
            require(r is None or r > 0.0, "waypoint_range", r, "must be > 0 m, or null: no limit")
            k = self.n_neighbours
            require(k is None or k >= 0, "n_neighbours", k, "a count >= 0, or null for all")
            require(self.n_rays >= 1, "n_rays", self.n_rays, "must be >= 1")
            require(self.n_sectors >= 1, "n_sectors", self.n_sectors, "must be >= 1")
            require(
                self.n_rays % self.n_sectors == 0,
                "n_rays",
                self.n_rays,
                f"must be divisible by n_sectors={self.n_sectors}",
            )
            require(self.max_range > 0.0, "max_range", self.max_range, "must be > 0 m")
            require(
                0.0 < self.hit_epsilon < self.max_range,
                "hit_epsilon",
                self.hit_epsilon,
                "must be > 0 m and below max_range",
            )
            require(
                abs(self.surface_offset) < 0.1,
                "surface_offset",
                self.surface_offset,
                "must be within +-0.1 m",
            )
            require(self.max_steps >= 1, "max_steps", self.max_steps, "must be >= 1")
            require(
                self.neighbour_order in ("nearest", "index"),
                "neighbour_order",
                self.neighbour_order,
                "allowed: nearest, index",
            )
            require(
                self.sector_obs in ("range", "point"),
                "sector_obs",
                self.sector_obs,
                "allowed: range, point",
            )
            require(
                self.tracer in ("auto", "esdf", "columns"),
                "tracer",
                self.tracer,
                "allowed: auto, esdf, columns",
            )
            require(
                self.range_noise_std >= 0.0,
                "range_noise_std",
                self.range_noise_std,
                "must be >= 0 m",
            )
            require(
                self.neighbour_noise_std >= 0.0,
                "neighbour_noise_std",
                self.neighbour_noise_std,
                "must be >= 0 m",
            )

    def __init__(self, params: Params, *, world: World, n_agents: int, **context: Any) -> None:
        super().__init__(params, world=world, n_agents=n_agents, **context)
        self.k_neighbours = neighbour_count(params.n_neighbours, self.n_agents)
        m = params.n_sectors
        self.components = (
            Component("velocity", 3, "world", "m/s", vector=3),
            Component("rotation", 9, "body->world", "-"),  # R(q), row-major
            Component("waypoint", 3, "world", "m", vector=3),  # p_wp - p, 0 when uninformed
            Component("neighbours", 3 * self.k_neighbours, "world", "m", vector=3),  # p_j - p
            *neighbour_velocities(params.neighbour_velocity, self.k_neighbours),
            # The closest return per sector, sectors in body-fixed order: its range, or its
            # point (x, y of each sector in turn).
            Component("sectors", m, "-", "m")
            if params.sector_obs == "range"
            else Component("sector_points", 2 * m, "world", "m", vector=2),
        )
        self._frame = ObservationFrame(self.components, params.frame)
        self.components = self._frame.components
        self.obs_dim = sum(c.size for c in self.components)
        self._cos, self._sin = _ray_table(params.n_rays)
        self._allocate(0)

    def _allocate(self, n_worlds: int) -> None:
        """Zeroed scan and sector buffers (float32, like the observation) for ``n_worlds``."""
        p, shape = self.params, (n_worlds, self.n_agents)
        self.scan = np.zeros((*shape, p.n_rays), dtype=np.float32)
        self.sector_ranges = np.zeros((*shape, p.n_sectors), dtype=np.float32)
        self.sector_points = np.zeros((*shape, p.n_sectors, 3), dtype=np.float32)

    def observe_worlds(
        self,
        worlds: np.ndarray,
        state: np.ndarray,
        waypoint: np.ndarray,
        informed: np.ndarray,
        out: np.ndarray,
        rng: np.random.Generator | None = None,
    ) -> None:
        # The scan and sector buffers keep every world: the observed worlds' rows are
        # computed in buffers of their own and written into them (observing into the
        # full-size buffers would resize them to the subset, and back at the next step).
        full = self.scan, self.sector_ranges, self.sector_points
        try:
            super().observe_worlds(worlds, state, waypoint, informed, out, rng)
            part = self.scan, self.sector_ranges, self.sector_points
        finally:
            self.scan, self.sector_ranges, self.sector_points = full
        if full[0].shape[0] == state.shape[0]:
            for whole, rows in zip(full, part):
                whole[worlds] = rows

    per_world = True

    def bind(self, batch: WorldBatch) -> None:
        if batch.per_world and batch.exact and self._columns is None:
            if self.params.tracer != "auto":
                raise ConfigError(
                    f"sensor.tracer={self.params.tracer}: per-world layouts have no ESDF grid "
                    f"to trace; with world.layouts=per_world use sensor.tracer=auto or columns"
                )
            # A base layout of no columns still draws columns per world: intersect those.
            self._columns, self._max_radius = np.zeros((1, 0, 5)), np.zeros(1)
            self._packed = packed_columns(self._columns)
        super().bind(batch)
        # One grid per map of a bank, made once: the tracer keeps what it derives from a
        # grid per grid object.
        self._maps = [
            _GridWorld(Esdf(batch.grid_origin, batch.grid_spacing, g)) for g in batch.grids
        ]

    def check_world(self, world: World) -> None:
        if world.esdf.values.ndim != 3 or min(world.esdf.shape) < 2:
            raise ConfigError(
                f"sensor=lidar: world {world.name!r} has an ESDF of shape {world.esdf.shape}; "
                f"it needs at least 2 nodes along each axis"
            )
        _ray_grid(world.esdf.values)  # decide once whether rays read one layer or all
        self._columns = _ray_columns(world, self.params.tracer)
        self._max_radius = _max_radius(self._columns)
        self._packed = None if self._columns is None else packed_columns(self._columns)

    def observe(
        self,
        state: np.ndarray,
        waypoint: np.ndarray,
        informed: np.ndarray,
        out: np.ndarray,
        rng: np.random.Generator | None = None,
    ) -> None:
        n_worlds = self._check(state, waypoint, informed, out)
        p = self.params
        if self.scan.shape[0] != n_worlds:
            self._allocate(n_worlds)
        range_noise = NO_NOISE3
        if p.range_noise_std > 0.0:
            range_noise = self._generator(rng).normal(
                0.0, p.range_noise_std, size=(n_worlds, self.n_agents, p.n_rays)
            )
        nb_noise = self.neighbour_noise(rng, n_worlds, p.neighbour_noise_std)
        full = p.full_scan or p.range_noise_std > 0.0  # noise applies to every true range
        columns, max_radius, packed = self._columns, self._max_radius, self._packed
        batch = self.worlds
        if batch is not None and batch.per_world and columns is not None:
            columns, max_radius = batch.columns, batch.max_radius
            packed = batch.packed, batch.zspan
        if batch is not None and batch.per_world and columns is None:
            self._scan_bank(state, full)
        else:
            layout = self.layout_rows(n_worlds)
            self._scan(self.world, columns, layout, state, full, self.scan, max_radius, packed)
        _lidar_kernel(
            state,
            waypoint,
            informed,
            self._cos,
            self._sin,
            p.n_sectors,
            p.max_range,
            p.neighbour_order == "nearest",
            self.k_neighbours,
            p.neighbour_velocity,
            p.sector_obs == "point",
            range_noise,
            nb_noise,
            out,
            self.scan,
            self.sector_ranges,
            self.sector_points,
            np.inf if p.waypoint_range is None else float(p.waypoint_range),
        )
        self._frame.apply(out)

    def _scan(
        self, world, columns, layout, state, full, scan, max_radius=None, packed=None
    ) -> None:
        p = self.params
        _scan_rays(
            world, columns, layout, state, self._cos, self._sin, p.n_sectors, p.max_range,
            p.surface_offset, p.hit_epsilon, p.max_steps, full, scan, max_radius, packed,
        )  # fmt: skip

    def _scan_bank(self, state: np.ndarray, full: bool) -> None:
        """Ranges in a bank of maps: the worlds of each map traced through its own grid."""
        layout = self.layout_rows(state.shape[0])
        for m in np.unique(layout):
            rows = np.flatnonzero(layout == m)
            part = np.empty((len(rows), *self.scan.shape[1:]), dtype=self.scan.dtype)
            view = self._maps[m]
            self._scan(view, None, layout[rows], np.ascontiguousarray(state[rows]), full, part)
            self.scan[rows] = part

    def ranges(self, world: World, positions: np.ndarray, yaw: np.ndarray) -> np.ndarray:
        """Noise-free ranges (n, n_rays), m, from ``positions`` (n, 3) at ``yaw`` (n,), rad."""
        p = self.params
        return _cast(
            world,
            positions,
            yaw,
            p.n_rays,
            p.max_range,
            p.surface_offset,
            p.hit_epsilon,
            p.max_steps,
            p.tracer,
        )


def cast_rays(
    world: World,
    positions: np.ndarray,
    yaw: np.ndarray,
    n_rays: int = 60,
    max_range: float = 10.0,
    tracer: str = "auto",
) -> np.ndarray:
    """Ranges (n, n_rays), m, of horizontal rays at headings ``yaw + 2 pi k / n_rays``.

    Rays start at ``positions`` (n, 3, world frame) and are cast as the sensor casts them
    (``tracer`` as in :class:`Lidar`): intersected with the world's columns when it has
    them, else sphere-traced through ``world.esdf``. A ray that hits nothing within
    ``max_range`` returns ``max_range``.
    """
    p = Lidar.Params()
    return _cast(
        world,
        positions,
        yaw,
        n_rays,
        max_range,
        p.surface_offset,
        p.hit_epsilon,
        p.max_steps,
        tracer,
    )


def _cast(world, positions, yaw, n_rays, max_range, level, eps, max_steps, tracer) -> np.ndarray:
    pos = np.ascontiguousarray(positions, dtype=np.float64).reshape(-1, 3)
    yaw = np.ascontiguousarray(yaw, dtype=np.float64).reshape(-1)
    if yaw.shape[0] != pos.shape[0]:
        raise ValueError(f"positions {pos.shape} and yaw {yaw.shape} disagree on n")
    cos_k, sin_k = _ray_table(n_rays)
    # The sensor's own tracers, fed a state of the given positions and headings, so both
    # give the same ranges.
    state = np.zeros((pos.shape[0], 1, 13))
    state[:, 0, 0:3] = pos
    state[:, 0, 6] = np.cos(yaw / 2)  # the quaternion of heading yaw
    state[:, 0, 9] = np.sin(yaw / 2)
    out = np.empty((pos.shape[0], 1, n_rays))
    columns = _ray_columns(world, tracer)
    layout = np.zeros(pos.shape[0], dtype=np.int64)
    _scan_rays(
        world, columns, layout, state, cos_k, sin_k, 1, float(max_range), float(level),
        float(eps), int(max_steps), True, out,
    )  # fmt: skip
    return out[:, 0]


def _scan_rays(
    world, columns, layout, state, cos_k, sin_k, m, max_range, level, eps, max_steps, full, scan,
    max_radius=None,
    packed=None,
) -> None:
    """Every agent's ranges into ``scan`` (W, A, n_rays): exact hits with ``columns``
    (L, C, 5), each layout sorted by x, world ``w`` seeing layout ``layout[w]``, when
    given, else sphere tracing through the ESDF. ``max_radius`` (L,) bounds each layout's
    radii, ``packed`` is the pair (packed, zspan) of ``columns`` (see
    :class:`~swarmkit.core.world.WorldBatch`); both are made from ``columns`` when not
    given. ``m`` sectors and ``full`` as in :class:`Lidar`."""
    if columns is not None:
        if max_radius is None:
            max_radius = _max_radius(columns)
        if packed is None:
            packed = packed_columns(columns)
        _column_scan_kernel(
            packed[0], packed[1], columns, max_radius, layout, state, cos_k, sin_k, max_range,
            scan,
        )  # fmt: skip
        return
    esdf = world.esdf
    grid, kinks = _ray_fields(esdf.values)
    _trace_kernel(
        grid, kinks, esdf.shape[2], esdf.origin, float(esdf.spacing), state,
        cos_k, sin_k, m, max_range, level, eps, max_steps, full, scan,
    )  # fmt: skip


def _ray_columns(world: World, tracer: str) -> np.ndarray | None:
    """The columns the rays are intersected with, or None to sphere-trace the ESDF.

    ``auto`` takes the columns of a world made of them: its ESDF is theirs, and a ray's
    exact intersection with a cylinder is both cheaper and exact, where the trace through
    the grid is within 1 cm of it outside gaps narrower than a grid cell.
    """
    if tracer == "esdf" or (tracer == "auto" and not world.has_primitives):
        return None
    if not world.has_primitives:
        raise ConfigError(
            f"sensor.tracer=columns: world {world.name!r} has no columns to intersect; "
            f"use sensor.tracer=esdf or auto"
        )
    # Sorted by x, as the tracer reads them (the order of a minimum does not matter).
    columns = np.asarray(world.columns, dtype=np.float64)
    return np.ascontiguousarray(columns[np.argsort(columns[:, 0], kind="stable")])[None]


def _max_radius(columns: np.ndarray | None) -> np.ndarray | None:
    """The largest radius of each layout of ``columns`` (L, C, 5), 0 for one of none."""
    if columns is None:
        return None
    return np.max(columns[:, :, 2], axis=1, initial=0.0)


class _GridWorld:
    """What the ESDF tracer reads of a world: its grid (one map of a bank)."""

    def __init__(self, esdf: Esdf) -> None:
        self.esdf = esdf


_GRIDS: dict[int, tuple[weakref.ref, np.ndarray, np.ndarray]] = {}


def _ray_grid(values: np.ndarray) -> np.ndarray:
    """The grid the rays read: one layer when the field does not depend on z, else all.

    Extruded worlds (vertical columns through floor and ceiling) have identical layers;
    their single layer halves the reads per lookup and fits in cache.
    """
    return _ray_fields(values)[0]


def _ray_fields(values: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``_ray_grid`` and its kink cells, kept per ESDF array (treated as immutable)."""
    key = id(values)
    hit = _GRIDS.get(key)
    if hit is not None and hit[0]() is values:
        return hit[1], hit[2]
    layer = values[:, :, :1]
    flat = bool(np.all(np.abs(values - layer) <= 1e-6))
    grid = np.ascontiguousarray(layer if flat else values)
    kinks = _kink_cells(grid)
    for k in [k for k, (ref, _, _) in _GRIDS.items() if ref() is None]:
        del _GRIDS[k]
    _GRIDS[key] = (weakref.ref(values), grid, kinks)
    return grid, kinks


def _kink_cells(grid: np.ndarray) -> np.ndarray:
    """The cells (nx - 1, ny - 1) bool where ``_slice_sharp`` may exceed the bilinear field.

    ``_kink1`` exceeds its line only where the second differences at both of its inner
    nodes are negative (concave). So a cell needs one of: such a pair along x in one of
    the four rows of its 4 x 4 nodes, or along y in one of the four columns (the first
    pass), or, for the second pass across the rows' (columns') values, a concave node
    on each of the cell's two rows (columns). At some height, for grids of several.
    Elsewhere a hit is refined on the cheaper bilinear field, which is the same there.
    """
    # Edge padding repeats the border nodes, as the interpolation's clamped indices do.
    g = np.pad(grid, ((1, 1), (1, 1), (0, 0)), mode="edge").astype(np.float64)
    tol = 1e-5  # m, above the float32 rounding of the grid's values
    cx = (g[:-2, 1:-1] - 2.0 * g[1:-1, 1:-1] + g[2:, 1:-1] < -tol).any(axis=2)
    cy = (g[1:-1, :-2] - 2.0 * g[1:-1, 1:-1] + g[1:-1, 2:] < -tol).any(axis=2)
    nx, ny = cx.shape
    rows = np.pad(cx[:-1] & cx[1:], ((0, 0), (1, 1)), mode="edge")  # (nx - 1, ny + 2)
    cols = np.pad(cy[:, :-1] & cy[:, 1:], ((1, 1), (0, 0)), mode="edge")  # (nx + 2, ny - 1)
    window = np.lib.stride_tricks.sliding_window_view
    kinks = window(rows, 4, axis=1)[:, : ny - 1].any(axis=-1)
    kinks |= window(cols, 4, axis=0)[: nx - 1].any(axis=-1)
    kinks |= (cy[:-1, :-1] | cy[1:, :-1]) & (cy[:-1, 1:] | cy[1:, 1:])
    kinks |= (cx[:-1, :-1] | cx[:-1, 1:]) & (cx[1:, :-1] | cx[1:, 1:])
    return np.ascontiguousarray(kinks)


def _ray_table(n_rays: int) -> tuple[np.ndarray, np.ndarray]:
    angles = 2.0 * np.pi * np.arange(n_rays) / n_rays
    return np.cos(angles), np.sin(angles)


# -- kernels --------------------------------------------------------------------------

# Reassociation and FMA contraction speed up the lookups; NaN and inf keep IEEE semantics
# so a diverged state cannot hang a ray.
_FAST = {"nsz", "arcp", "contract", "afn", "reassoc"}
# Settling a ray near a surface (``_settle``). Where the field falls at least _STEEP per
# metre along the ray, its crossing of the surface level lies within hit_epsilon /
# _STEEP of the sample and one secant step finds it, as it always has. Where it falls
# slower the ray is grazing: it steps on by at least hit_epsilon until the field either
# crosses the level, and the crossing is bracketed and refined, or rises again and the
# ray flies on. A bracket is refined until the field is within _ROOT_TOL of the level,
# it is _ROOT_WIDTH wide (one secant step then errs by well under 0.1 mm), or after
# _ROOT_ITERS lookups.
_STEEP = 0.2  # -, fall of the field per metre along the ray
_ROOT_TOL = 1e-4  # m
_ROOT_WIDTH = 0.01  # m
_ROOT_ITERS = 8  # count
_GRAZE_STEP = 0.05  # m, longest step of a grazing ray (it skips at most a 1.6 mm deep
#                     cut through a 0.2 m column, far inside the range's tolerance)


@nb.njit(cache=True, inline="always", fastmath=_FAST)
def _slice_value(values, k, fz, oz2, spacing, gx, gy):
    """Trilinear ESDF value (m) at grid coordinates (gx, gy) on a fixed height.

    The interpolation of ``esdf_point`` with the z index ``k``, weight ``fz`` and the
    squared out-of-grid z offset ``oz2`` (grid units) computed once per agent. A grid
    of one layer is a z-independent field: bilinear, half the reads.
    """
    nx, ny = values.shape[0], values.shape[1]
    inside = gx >= 0.0 and gy >= 0.0 and gx < nx - 1.0 and gy < ny - 1.0
    if inside:
        cx, cy = gx, gy
        i = int(gx)
        j = int(gy)
    else:
        cx = min(max(gx, 0.0), nx - 1.0)
        cy = min(max(gy, 0.0), ny - 1.0)
        i = min(int(cx), nx - 2)
        j = min(int(cy), ny - 2)
    fx = cx - i
    fy = cy - j
    if values.shape[2] == 1:
        v00 = values[i, j, 0]
        v10 = values[i + 1, j, 0]
        v01 = values[i, j + 1, 0]
        v11 = values[i + 1, j + 1, 0]
    else:
        gz = 1.0 - fz
        v00 = values[i, j, k] * gz + values[i, j, k + 1] * fz
        v10 = values[i + 1, j, k] * gz + values[i + 1, j, k + 1] * fz
        v01 = values[i, j + 1, k] * gz + values[i, j + 1, k + 1] * fz
        v11 = values[i + 1, j + 1, k] * gz + values[i + 1, j + 1, k + 1] * fz
    a = v00 + (v10 - v00) * fx
    b = v01 + (v11 - v01) * fx
    v = a + (b - a) * fy
    if not inside or oz2 != 0.0:
        ox = gx - cx
        oy = gy - cy
        v += np.sqrt(ox * ox + oy * oy + oz2) * spacing
    return v


@nb.njit(cache=True, fastmath=_FAST)
def _kink1(fm, f0, f1, f2, u):
    """Interpolation at ``u`` in [0, 1] between f0 and f1 that keeps a concave kink.

    Linear interpolation cuts the kink where two obstacles' distances meet (the field is
    their minimum) and so underestimates there; each side's straight continuation from
    its outer neighbour (fm or f2) meets the other in the kink itself. Where the field
    is convex (near one obstacle) those continuations lie below the line and the line
    stays: the result is never below linear interpolation.
    """
    line = f0 + (f1 - f0) * u
    kink = min(f0 + (f0 - fm) * u, f1 + (f1 - f2) * (1.0 - u))
    return max(line, kink)


@nb.njit(cache=True, fastmath=_FAST)
def _node(values, i, j, k, fz):
    """The grid's value at node (i, j) on the height of ``_slice_value``'s ``k``, ``fz``, m."""
    if values.shape[2] == 1:
        return values[i, j, 0]
    return values[i, j, k] * (1.0 - fz) + values[i, j, k + 1] * fz


@nb.njit(cache=True, fastmath=_FAST)
def _slice_sharp(values, k, fz, oz2, spacing, gx, gy):
    """The ESDF at (gx, gy) on the height of ``_slice_value`` from the 4 x 4 nodes around
    it, m: ``_kink1`` along x, then across those rows along y, and the other way round;
    the larger of both. Never below the bilinear ``_slice_value``, and closer to the true
    distance in gaps between obstacles narrower than a few cells (bilinear: up to 4.3 cm
    low in a 0.1 m grid of 0.2 m columns, this: up to 1.7 cm)."""
    nx, ny = values.shape[0], values.shape[1]
    cx = min(max(gx, 0.0), nx - 1.0)
    cy = min(max(gy, 0.0), ny - 1.0)
    i = min(int(cx), nx - 2)
    j = min(int(cy), ny - 2)
    fx = cx - i
    fy = cy - j
    im, i1, i2 = max(i - 1, 0), i + 1, min(i + 2, nx - 1)
    jm, j1, j2 = max(j - 1, 0), j + 1, min(j + 2, ny - 1)
    # Each node is read twice (for rows and for columns): this runs once per
    # candidate hit, not per step, and scalars stay in registers where an array would not.
    rm = _kink1(
        _node(values, im, jm, k, fz), _node(values, i, jm, k, fz),
        _node(values, i1, jm, k, fz), _node(values, i2, jm, k, fz), fx,
    )  # fmt: skip
    r0 = _kink1(
        _node(values, im, j, k, fz), _node(values, i, j, k, fz),
        _node(values, i1, j, k, fz), _node(values, i2, j, k, fz), fx,
    )  # fmt: skip
    r1 = _kink1(
        _node(values, im, j1, k, fz), _node(values, i, j1, k, fz),
        _node(values, i1, j1, k, fz), _node(values, i2, j1, k, fz), fx,
    )  # fmt: skip
    r2 = _kink1(
        _node(values, im, j2, k, fz), _node(values, i, j2, k, fz),
        _node(values, i1, j2, k, fz), _node(values, i2, j2, k, fz), fx,
    )  # fmt: skip
    cm = _kink1(
        _node(values, im, jm, k, fz), _node(values, im, j, k, fz),
        _node(values, im, j1, k, fz), _node(values, im, j2, k, fz), fy,
    )  # fmt: skip
    c0 = _kink1(
        _node(values, i, jm, k, fz), _node(values, i, j, k, fz),
        _node(values, i, j1, k, fz), _node(values, i, j2, k, fz), fy,
    )  # fmt: skip
    c1 = _kink1(
        _node(values, i1, jm, k, fz), _node(values, i1, j, k, fz),
        _node(values, i1, j1, k, fz), _node(values, i1, j2, k, fz), fy,
    )  # fmt: skip
    c2 = _kink1(
        _node(values, i2, jm, k, fz), _node(values, i2, j, k, fz),
        _node(values, i2, j1, k, fz), _node(values, i2, j2, k, fz), fy,
    )  # fmt: skip
    xy = _kink1(rm, r0, r1, r2, fy)
    yx = _kink1(cm, c0, c1, c2, fx)
    ox = gx - cx
    oy = gy - cy
    return max(xy, yx) + np.sqrt(ox * ox + oy * oy + oz2) * spacing


@nb.njit(cache=True, fastmath=_FAST)
def _field(values, k, fz, oz2, spacing, gx, gy, sharp):
    """``_slice_sharp`` where ``sharp``, else ``_slice_value``, m."""
    if sharp:
        return _slice_sharp(values, k, fz, oz2, spacing, gx, gy)
    return _slice_value(values, k, fz, oz2, spacing, gx, gy)


@nb.njit(cache=True, fastmath=_FAST)
def _slice_root(values, k, fz, oz2, spacing, level, gx0, gy0, dx, dy, ta, da, tb, db, sharp):
    """Where a ray crosses the surface level between ``ta`` and ``tb``, m along the ray.

    ``da`` > 0 and ``db`` <= 0 are the field (``_field``) minus ``level`` at either end;
    ``dx``, ``dy`` the ray's direction in grid units per metre. Regula falsi with the
    Illinois rule (an end kept twice has its value halved), so the bracket always holds
    the crossing and shrinks even where the field curves, as it does along a grazing ray.
    """
    side = 0
    for _ in range(_ROOT_ITERS):
        if tb - ta <= _ROOT_WIDTH:
            break
        tm = ta + da * (tb - ta) / (da - db)
        dm = _field(values, k, fz, oz2, spacing, gx0 + tm * dx, gy0 + tm * dy, sharp) - level
        if abs(dm) < _ROOT_TOL:
            return tm
        if dm > 0.0:
            ta, da = tm, dm
            if side == 1:
                db *= 0.5
            side = 1
        else:
            tb, db = tm, dm
            if side == -1:
                da *= 0.5
            side = -1
    return ta + da * (tb - ta) / (da - db)


@nb.njit(cache=True, inline="always")
def _kink_cell(kinks, gx, gy):
    """Whether the cell around grid point (gx, gy) may hold a kink (``_ray_fields``)."""
    nx, ny = kinks.shape[0] + 1, kinks.shape[1] + 1
    i = min(int(min(max(gx, 0.0), nx - 1.0)), nx - 2)
    j = min(int(min(max(gy, 0.0), ny - 1.0)), ny - 2)
    return kinks[i, j]


@nb.njit(cache=True, fastmath=_FAST)
def _settle(values, kinks, k, fz, oz2, spacing, level, eps, gx0, gy0, dx, dy, t0, d0, t, d):
    """Settle a ray whose field ``d`` (minus ``level``) at ``t`` came below ``eps``,
    its last sample before being ``d0`` at ``t0`` (grid and ray as in ``_slice_root``).

    Returns (hit, d, step): the hit, m along the ray, or -1 while the ray grazes a
    surface; then ``d`` is the field at ``t`` and ``step`` how far the ray goes on, m.

    Where the field falls steeply (_STEEP) the secant through the last two samples meets
    the level within ``eps`` / _STEEP. A grazing ray instead steps to where that secant
    meets the level, at least ``eps`` and at most _GRAZE_STEP: near a convex obstacle
    the field is convex along the ray and the secant never passes its crossing, so a ray
    that meets the surface brackets it within a few steps, and one that passes it flies
    on once the field rises. In cells that may hold a kink (``kinks``) the field is
    ``_slice_sharp``, and only a bracketed crossing counts: a gap between two obstacles
    that the bilinear field closes stays open, and one the sharp field narrows to
    less than ``eps`` is flown through, not taken for a surface.
    """
    gx = gx0 + t * dx
    gy = gy0 + t * dy
    sharp = _kink_cell(kinks, gx, gy)
    if sharp:
        d = _slice_sharp(values, k, fz, oz2, spacing, gx, gy) - level
    if d <= 0.0:
        hit = _slice_root(values, k, fz, oz2, spacing, level, gx0, gy0, dx, dy, t0, d0, t, d, sharp)
        return hit, d, 0.0
    slope = (d0 - d) / (t - t0)
    if not sharp and slope >= _STEEP:
        return t + d / slope, d, 0.0
    if d >= eps:
        return -1.0, d, d
    if slope <= 0.0:
        return -1.0, d, eps
    return -1.0, d, min(max(d / slope, eps), _GRAZE_STEP)


@nb.njit(cache=True, inline="always", fastmath=_FAST)
def _scan_one(
    values,
    kinks,
    nz,
    origin,
    spacing,
    px,
    py,
    pz,
    yaw,
    cos_k,
    sin_k,
    sector,
    max_range,
    level,
    eps,
    max_steps,
    full,
    row,
    t_cur,
    t_prev,
    d_prev,
    dir_x,
    dir_y,
    active,
    best,
):
    """Sphere-trace the rays of one agent into ``row``, m.

    The rays advance in lockstep, one lookup per live ray per sweep: the lookups of
    different rays are independent, so the CPU overlaps them instead of waiting on one
    ray's chain. ``values`` is the ESDF grid, or its single layer when the field does not
    depend on z; ``nz`` is the grid's node count in z. ``level`` is the ESDF value taken
    as the surface. Unless ``full``, a ray stops once it cannot beat the closest return
    of its sector (``sector[r]``; ``best`` holds one per sector) and ``row`` gets a lower
    bound for it.
    """
    n = cos_k.shape[0]
    inv = 1.0 / spacing
    gz = (pz - origin[2]) * inv
    cz = min(max(gz, 0.0), nz - 1.0)
    k = min(int(cz), nz - 2)
    fz = cz - k
    oz2 = (gz - cz) * (gz - cz)
    gx0 = (px - origin[0]) * inv
    gy0 = (py - origin[1]) * inv
    d0 = _slice_value(values, k, fz, oz2, spacing, gx0, gy0) - level
    if d0 <= 0.0:  # on or inside an obstacle: every ray is blocked at once
        for r in range(n):
            row[r] = 0.0
        return
    c, s = np.cos(yaw), np.sin(yaw)
    for r in range(n):
        dir_x[r] = (c * cos_k[r] - s * sin_k[r]) * inv
        dir_y[r] = (s * cos_k[r] + c * sin_k[r]) * inv
        # The ESDF value at the agent clears a disc shared by all rays: start on its rim.
        t_cur[r] = d0
        t_prev[r] = 0.0
        d_prev[r] = d0
        active[r] = r
    for q in range(best.shape[0]):
        best[q] = max_range
    n_live = n
    for _ in range(max_steps):
        if n_live == 0:
            break
        kept = 0
        for q in range(n_live):
            r = active[q]
            t = t_cur[r]
            stop = max_range if full else best[sector[r]]
            if t >= stop:
                row[r] = min(t, max_range)
                continue
            d = (
                _slice_value(values, k, fz, oz2, spacing, gx0 + t * dir_x[r], gy0 + t * dir_y[r])
                - level
            )
            step = d
            if d < eps:
                # The common case inline, as in _trace_layer.
                slope = (d_prev[r] - d) / (t - t_prev[r])
                if (
                    d > 0.0
                    and slope >= _STEEP
                    and not _kink_cell(kinks, gx0 + t * dir_x[r], gy0 + t * dir_y[r])
                ):
                    hit = t + d / slope
                else:
                    hit, d, step = _settle(
                        values, kinks, k, fz, oz2, spacing, level, eps, gx0, gy0, dir_x[r],
                        dir_y[r], t_prev[r], d_prev[r], t, d,
                    )  # fmt: skip
                if hit >= 0.0:
                    hit = min(hit, max_range)
                    row[r] = hit
                    if hit < best[sector[r]]:
                        best[sector[r]] = hit
                    continue
            t_prev[r] = t
            d_prev[r] = d
            t_cur[r] = t + step
            active[kept] = r
            kept += 1
        n_live = kept
    for q in range(n_live):  # out of steps while grazing a surface: t is close to it
        r = active[q]
        row[r] = min(t_cur[r], max_range)


# -- the one-layer tracer ---------------------------------------------------------------
# On a one-layer grid the rays of an agent are traced in sweeps: one branch-free loop
# looks up the ESDF for every live ray (LLVM vectorizes it, the grid reads becoming
# gathers), then a scalar pass settles the rays that hit or left the range and packs
# the live ones to the front. The samples, hits and ranges are those of ``_scan_one``
# up to rounding. LLVM vectorizes the lookup loop only inside a parallel kernel whose
# arrays it may assume distinct, so these kernels index their outputs directly and
# take no views (a view of an argument counts as an alias).

_AGENTS_PER_CHUNK = 64  # agents per parallel work item; the ray scratch is allocated once per item


@nb.njit(cache=True, inline="always", fastmath=_FAST)
def _layer_value(flat, nx, ny, oz2, spacing, gx, gy):
    """``_slice_value`` on a one-layer grid (``flat``, C order of its nx x ny nodes), m.

    The clamped interpolation and the out-of-grid distance are computed everywhere: inside
    the grid the clamps do nothing and the distance is zero, and no branch is left.
    """
    cx = min(max(gx, 0.0), nx - 1.0)
    cy = min(max(gy, 0.0), ny - 1.0)
    i = min(int(cx), nx - 2)
    j = min(int(cy), ny - 2)
    fx = cx - i
    fy = cy - j
    n = i * ny + j
    v00 = flat[n]
    v10 = flat[n + ny]
    v01 = flat[n + 1]
    v11 = flat[n + ny + 1]
    a = v00 + (v10 - v00) * fx
    b = v01 + (v11 - v01) * fx
    ox = gx - cx
    oy = gy - cy
    return a + (b - a) * fy + np.sqrt(ox * ox + oy * oy + oz2) * spacing


@nb.njit(cache=True, inline="always", fastmath=_FAST)
def _trace_layer(
    values,
    kinks,
    flat,
    nz,
    origin,
    spacing,
    px,
    py,
    pz,
    yaw,
    cos_k,
    sin_k,
    sector,
    max_range,
    level,
    eps,
    max_steps,
    full,
    out,
    w,
    a,
    t,
    t_prev,
    d_prev,
    dir_x,
    dir_y,
    d,
    ray,
    best,
):
    """Sphere-trace the rays of one agent into ``out[w, a]``, m, as ``_scan_one`` does:
    unless ``full``, a ray stops once it cannot beat its sector's closest return.
    ``t`` ... ``ray`` are scratch of one entry per ray, ``best`` of one per sector.
    ``values`` is the one-layer grid, ``flat`` the same nodes in one row, ``kinks`` its
    kink cells (``_ray_fields``)."""
    n = cos_k.shape[0]
    nx, ny = values.shape[0], values.shape[1]
    inv = 1.0 / spacing
    gz = (pz - origin[2]) * inv
    cz = min(max(gz, 0.0), nz - 1.0)
    oz2 = (gz - cz) * (gz - cz)
    gx0 = (px - origin[0]) * inv
    gy0 = (py - origin[1]) * inv
    d0 = _layer_value(flat, nx, ny, oz2, spacing, gx0, gy0) - level
    if d0 <= 0.0:  # on or inside an obstacle: every ray is blocked at once
        for r in range(n):
            out[w, a, r] = 0.0
        return
    c, s = np.cos(yaw), np.sin(yaw)
    for r in range(n):
        dir_x[r] = (c * cos_k[r] - s * sin_k[r]) * inv
        dir_y[r] = (s * cos_k[r] + c * sin_k[r]) * inv
        # The ESDF value at the agent clears a disc shared by all rays: start on its rim.
        t[r] = d0
        t_prev[r] = 0.0
        d_prev[r] = d0
        ray[r] = r
    for q in range(best.shape[0]):
        best[q] = max_range
    n_live = n
    for _ in range(max_steps):
        if n_live == 0:
            break
        for q in range(n_live):  # the vectorized sweep
            tq = t[q]
            d[q] = (
                _layer_value(flat, nx, ny, oz2, spacing, gx0 + tq * dir_x[q], gy0 + tq * dir_y[q])
                - level
            )
        kept = 0
        for q in range(n_live):  # in ray order, so ``best`` evolves as in _scan_one
            tq = t[q]
            r = ray[q]
            if tq >= (max_range if full else best[sector[r]]):
                out[w, a, r] = min(tq, max_range)
                continue
            dq = d[q]
            step = dq
            if dq < eps:
                # The common case stays inline, off the call to _settle (which cost 7% of a
                # full scan when every hit took it): a steep fall outside any kink cell.
                slope = (d_prev[q] - dq) / (tq - t_prev[q])
                if (
                    dq > 0.0
                    and slope >= _STEEP
                    and not _kink_cell(kinks, gx0 + tq * dir_x[q], gy0 + tq * dir_y[q])
                ):
                    hit = tq + dq / slope
                else:
                    hit, dq, step = _settle(
                        values, kinks, 0, 0.0, oz2, spacing, level, eps, gx0, gy0, dir_x[q],
                        dir_y[q], t_prev[q], d_prev[q], tq, dq,
                    )  # fmt: skip
                if hit >= 0.0:
                    hit = min(hit, max_range)
                    out[w, a, r] = hit
                    if hit < best[sector[r]]:
                        best[sector[r]] = hit
                    continue
            t[kept] = tq + step
            t_prev[kept] = tq
            d_prev[kept] = dq
            dir_x[kept] = dir_x[q]
            dir_y[kept] = dir_y[q]
            ray[kept] = r
            kept += 1
        n_live = kept
    for q in range(n_live):  # out of steps while grazing a surface: t is close to it
        out[w, a, ray[q]] = min(t[q], max_range)


@nb.njit(cache=True, parallel=True, fastmath=_FAST)
def _trace_kernel(
    values, kinks, nz, origin, spacing, state, cos_k, sin_k, m, max_range, level, eps,
    max_steps, full, scan,
):  # fmt: skip
    """Every agent's scan, ``scan`` (W, A, n_rays) m, sphere-traced through ``values``:
    by the SIMD tracer when the grid is one layer (``_ray_grid``), else through the
    full 3D grid; ``kinks`` its kink cells (``_ray_fields``), ``m`` sectors."""
    n_agents = state.shape[1]
    total = state.shape[0] * n_agents
    n = cos_k.shape[0]
    sector = np.arange(n) // (n // m)
    layer = values.shape[2] == 1
    flat = values.reshape(-1)
    for chunk in nb.prange((total + _AGENTS_PER_CHUNK - 1) // _AGENTS_PER_CHUNK):
        # One statement per array: unpacking a tuple of arrays counts as an alias.
        t = np.empty(n)
        t_prev = np.empty(n)
        d_prev = np.empty(n)
        d = np.empty(n)
        dir_x = np.empty(n)
        dir_y = np.empty(n)
        ray = np.empty(n, dtype=np.int64)
        best = np.empty(m)
        for k in range(chunk * _AGENTS_PER_CHUNK, min((chunk + 1) * _AGENTS_PER_CHUNK, total)):
            w = k // n_agents
            a = k - w * n_agents
            yaw = yaw_of(state[w, a, 6], state[w, a, 7], state[w, a, 8], state[w, a, 9])
            if layer:
                _trace_layer(
                    values, kinks, flat, nz, origin, spacing,
                    state[w, a, 0], state[w, a, 1], state[w, a, 2], yaw,
                    cos_k, sin_k, sector, max_range, level, eps, max_steps, full,
                    scan, w, a, t, t_prev, d_prev, dir_x, dir_y, d, ray, best,
                )  # fmt: skip
            else:
                _scan_one(
                    values, kinks, nz, origin, spacing,
                    state[w, a, 0], state[w, a, 1], state[w, a, 2], yaw,
                    cos_k, sin_k, sector, max_range, level, eps, max_steps, full,
                    scan[w, a], t, t_prev, d_prev, dir_x, dir_y, ray, best,
                )  # fmt: skip


@nb.njit(cache=True, parallel=True, fastmath=_FAST)
def _lidar_kernel(
    state,
    waypoint,
    informed,
    cos_k,
    sin_k,
    m,
    max_range,
    nearest,
    k_nb,
    velocities,
    points,
    range_noise,
    nb_noise,
    out,
    scan,
    sector_ranges,
    sector_points,
    reach,
):
    """The observation and the sector minima, from the ranges already in ``scan``;
    ``points``: the observation holds each sector's closest point (x, y) instead of its
    range."""
    n_worlds, n_agents = state.shape[0], state.shape[1]
    n_rays = cos_k.shape[0]
    per = n_rays // m
    noisy = range_noise.shape[0] > 0
    o_vel = 15 + 3 * k_nb if velocities else -1
    o_sec = 15 + 3 * k_nb * (2 if velocities else 1)
    per_chunk = max(_AGENTS_PER_CHUNK // n_agents, 1)  # worlds per parallel work item
    for chunk in nb.prange((n_worlds + per_chunk - 1) // per_chunk):
        rel = np.empty((n_agents, 3))
        dist = np.empty(n_agents)
        order = np.empty(n_agents, dtype=np.int64)
        for w in range(chunk * per_chunk, min((chunk + 1) * per_chunk, n_worlds)):
            for a in range(n_agents):
                o = out[w, a]
                qw, qx, qy, qz = state[w, a, 6], state[w, a, 7], state[w, a, 8], state[w, a, 9]
                yaw = yaw_of(qw, qx, qy, qz)
                row = scan[w, a]
                if noisy:
                    # A ray without a return stays without one; returns stay in [0, max_range].
                    for r in range(n_rays):
                        if row[r] < max_range:
                            row[r] = min(max(row[r] + range_noise[w, a, r], 0.0), max_range)
                for d in range(3):
                    o[d] = state[w, a, 3 + d]
                write_rotation(qw, qx, qy, qz, o, 3)
                write_waypoint(state, waypoint, informed, w, a, o, 12, reach)
                c, s = np.cos(yaw), np.sin(yaw)
                write_neighbours(
                    state, w, a, nb_noise, nearest, rel, dist, order, o, 15, k_nb,
                    max_range * c, max_range * s, o_vel,
                )  # fmt: skip
                for sec in range(m):
                    k = sec * per
                    for r in range(sec * per + 1, (sec + 1) * per):
                        if row[r] < row[k]:
                            k = r
                    d = row[k]
                    x = d * (c * cos_k[k] - s * sin_k[k])
                    y = d * (s * cos_k[k] + c * sin_k[k])
                    sector_ranges[w, a, sec] = d
                    sector_points[w, a, sec, 0] = x
                    sector_points[w, a, sec, 1] = y
                    sector_points[w, a, sec, 2] = 0.0
                    if points:
                        o[o_sec + 2 * sec] = x
                        o[o_sec + 2 * sec + 1] = y
                    else:
                        o[o_sec + sec] = d


@nb.njit(cache=True, inline="always")
def _intersect_columns(
    packed, zspan, columns, max_radius, px, py, pz, yaw, cos_k, sin_k, max_range, row,
    dir_x, dir_y,
):  # fmt: skip
    """Exact ranges of one agent's horizontal rays against vertical columns, into ``row``.

    A column [x, y, r, z_min, z_max] is seen at the agent's height pz when z_min <= pz <=
    z_max. A layout whose columns share one height range is read packed: ``packed`` (3,
    C) its x, y and radius rows sorted by x, ``zspan`` (2,) that range, tested once;
    else (``zspan`` NaN) ``columns`` (C, 5) is read, the same rows unpacked, with each
    column's heights. None has a radius above ``max_radius``: only the rows whose x lies
    within ``max_range + max_radius`` of the agent's are read (a binary search finds the
    first), and of those only the columns closer than ``max_range`` + r are visited, and
    of each only the rays within a bound of its angular half-width asin(r / D) of its
    bearing: every hit still passes the exact ray-circle test, so the window, the
    approximate bearing and the bound only decide which rays to test. An agent inside a
    column reads 0 on every ray, as the ESDF tracer does; a NaN position or heading
    reads NaN.
    """
    n = cos_k.shape[0]
    # Rays per radian: a product instead of two divisions per column. The bound in
    # _hit_column is widened by 1e-3 rad, far beyond the rounding that this changes.
    per_rad = n / (2.0 * np.pi)
    c, s = np.cos(yaw), np.sin(yaw)
    for r in range(n):
        row[r] = max_range
        dir_x[r] = c * cos_k[r] - s * sin_k[r]
        dir_y[r] = s * cos_k[r] + c * sin_k[r]
    if np.isnan(px) or np.isnan(py) or np.isnan(pz) or np.isnan(yaw):
        for r in range(n):
            row[r] = np.nan
        return
    # The window of rows in reach along x: rows that lie farther in x alone cannot be.
    window = max_range + max_radius
    lo_x, hi_x = px - window, px + window
    if np.isnan(zspan[0]):
        for j in range(first_row_from(columns[:, 0], lo_x), columns.shape[0]):
            if columns[j, 0] >= hi_x:
                break
            if pz < columns[j, 3] or pz > columns[j, 4]:
                continue
            dx = columns[j, 0] - px
            dy = columns[j, 1] - py
            if _hit_column(dx, dy, columns[j, 2], yaw, per_rad, max_range, row, dir_x, dir_y):
                return
        return
    if pz < zspan[0] or pz > zspan[1]:
        return  # above or below every column
    xs, ys, rs = packed[0], packed[1], packed[2]
    for j in range(first_row_from(xs, lo_x), xs.shape[0]):
        if xs[j] >= hi_x:
            break
        dx = xs[j] - px
        dy = ys[j] - py
        if _hit_column(dx, dy, rs[j], yaw, per_rad, max_range, row, dir_x, dir_y):
            return


@nb.njit(cache=True, inline="always")
def _hit_column(dx, dy, rad, yaw, per_rad, max_range, row, dir_x, dir_y):
    """The hits with one column of radius ``rad`` at (dx, dy) from the agent, into
    ``row`` (see :func:`_intersect_columns`, ``per_rad`` rays per radian); True when the
    agent is inside it (every ray reads 0 and the scan is done)."""
    n = row.shape[0]
    d2 = dx * dx + dy * dy
    reach = max_range + rad
    if d2 >= reach * reach:
        return False
    c2 = d2 - rad * rad
    if c2 <= 0.0:
        for r in range(n):
            row[r] = 0.0
        return True
    d = np.sqrt(d2)
    bearing = _bearing(dx, dy) - yaw  # in (-2 pi, 2 pi): the heading is finite
    if bearing < 0.0:
        bearing += 2.0 * np.pi
    x = rad / d
    # An upper bound of asin(x) (x (1 + 0.3 x^2) >= asin x up to x = 0.7), widened by far
    # more than the bearing's error.
    half = (x * (1.0 + 0.3 * x * x) if x < 0.7 else 0.5 * np.pi) + 1e-3
    # Rays k with |2 pi k / n - bearing| <= half; bearing - half > -pi, so +n floors.
    lo = int((bearing - half) * per_rad + n + 1.0) - n
    hi = int((bearing + half) * per_rad)
    for k in range(lo, hi + 1):
        r = k + n if k < 0 else (k - n if k >= n else k)
        b = dx * dir_x[r] + dy * dir_y[r]
        disc = b * b - c2
        if b > 0.0 and disc >= 0.0:
            t = b - np.sqrt(disc)
            if t < row[r]:
                row[r] = t
    return False


@nb.njit(cache=True, inline="always")
def _bearing(dx, dy):
    """atan2(dy, dx) within 2e-5 rad, rad: it only picks the rays to test, with a margin."""
    ax, ay = abs(dx), abs(dy)
    big = max(ax, ay)
    if big == 0.0:
        return 0.0
    z = min(ax, ay) / big
    z2 = z * z
    a = z * (0.9998660 + z2 * (-0.3302995 + z2 * (0.1801410 + z2 * (-0.0851330 + z2 * 0.0208351))))
    if ay > ax:
        a = 0.5 * np.pi - a
    if dx < 0.0:
        a = np.pi - a
    # The sign as a product, not a branch: whether a column lies to the right or the left
    # is a coin toss from column to column of a layout per world (-0.0 keeps a, as before).
    return a * (1.0 - 2.0 * np.float64(dy < 0.0))


@nb.njit(cache=True, parallel=True)
def _column_scan_kernel(
    packed, zspan, columns, max_radius, layout, state, cos_k, sin_k, max_range, scan
):
    """Every agent's scan, ``scan`` (W, A, n_rays) m, from the exact hits with the columns
    (L, C, 5) of each world's layout ``layout[w]``, each layout's rows sorted by x, read
    packed (``packed`` (L, 3, C), ``zspan`` (L, 2): see :func:`_intersect_columns`), and
    no radius above its ``max_radius`` (L,). With a layout per world, the first agent of
    a world prefetches the packed layout of the world two ahead: per-world layouts are
    too many to stay in the caches between steps."""
    n_worlds, n_agents = state.shape[0], state.shape[1]
    total = n_worlds * n_agents
    n = cos_k.shape[0]
    for chunk in nb.prange((total + _AGENTS_PER_CHUNK - 1) // _AGENTS_PER_CHUNK):
        dir_x = np.empty(n)
        dir_y = np.empty(n)
        for k in range(chunk * _AGENTS_PER_CHUNK, min((chunk + 1) * _AGENTS_PER_CHUNK, total)):
            w = k // n_agents
            a = k - w * n_agents
            g = layout[w]
            if a == 0:
                prefetch_ahead(layout, packed, w)
            yaw = yaw_of(state[w, a, 6], state[w, a, 7], state[w, a, 8], state[w, a, 9])
            _intersect_columns(
                packed[g], zspan[g], columns[g], max_radius[g], state[w, a, 0], state[w, a, 1],
                state[w, a, 2], yaw, cos_k, sin_k, max_range, scan[w, a], dir_x, dir_y,
            )  # fmt: skip

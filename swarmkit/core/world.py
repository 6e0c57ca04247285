"""The world contract: bounds, an ESDF, optional primitives, and tracks.

Frames and units: world frame, x forward, y left, z up (thesis section 3.3); metres.
The floor is the bottom face of the bounds: touching it or leaving the bounds is a
collision, as is an ESDF value below the agent radius.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from functools import cached_property
from typing import ClassVar

import numba as nb
import numpy as np
from llvmlite import ir
from numba import types
from numba.core import cgutils
from numba.extending import intrinsic

from swarmkit.core.errors import ConfigError


@dataclass(frozen=True)
class Waypoint:
    """An oriented circle the agents fly through (thesis section 3.2)."""

    position: np.ndarray  # (3,) centre, m, world frame
    normal: np.ndarray  # (3,) unit normal of the circle's plane, the direction of flight
    radius: float  # tolerance alpha_wp, m


@dataclass
class Track:
    """A sequence of waypoints plus start positions for up to ``len(starts)`` agents."""

    name: str
    waypoints: list[Waypoint]
    starts: np.ndarray  # (k, 3) start positions, m, world frame
    start_yaw: float = 0.0  # rad, heading of every agent at the start

    @property
    def positions(self) -> np.ndarray:
        return np.array([w.position for w in self.waypoints], dtype=np.float64).reshape(-1, 3)

    @property
    def normals(self) -> np.ndarray:
        return np.array([w.normal for w in self.waypoints], dtype=np.float64).reshape(-1, 3)

    @property
    def radii(self) -> np.ndarray:
        return np.array([w.radius for w in self.waypoints], dtype=np.float64)

    @property
    def start_centre(self) -> np.ndarray:
        return self.starts.mean(axis=0)

    @property
    def length(self) -> float:
        """Polyline length from the start centroid through every waypoint, m."""
        pts = np.vstack([self.start_centre[None], self.positions])
        return float(np.linalg.norm(np.diff(pts, axis=0), axis=1).sum())


@dataclass
class Esdf:
    """Euclidean signed distance field on a regular grid (thesis section 4.1.1).

    ``values[i, j, k]`` is the signed distance (m, negative inside obstacles) at the
    node ``origin + spacing * (i, j, k)``.
    """

    origin: np.ndarray  # (3,) world position of node (0, 0, 0), m
    spacing: float  # grid spacing, m
    values: np.ndarray  # (nx, ny, nz) float32, m
    # How the field was made (builder, cache file, build time); never compared.
    meta: dict = field(default_factory=dict, repr=False, compare=False)

    def __post_init__(self) -> None:
        self.origin = np.ascontiguousarray(self.origin, dtype=np.float64).reshape(3)
        self.spacing = float(self.spacing)
        self.values = np.ascontiguousarray(self.values, dtype=np.float32)
        if self.values.ndim != 3 or min(self.values.shape) < 2:
            # The trilinear kernel reads the 2 x 2 x 2 nodes around a point.
            raise ValueError(
                f"ESDF values must be a 3D grid of at least 2 nodes per axis, "
                f"got shape {self.values.shape}"
            )
        if not self.spacing > 0.0:
            raise ValueError(f"ESDF spacing must be > 0 m, got {self.spacing}")

    @property
    def shape(self) -> tuple[int, int, int]:
        return self.values.shape  # type: ignore[return-value]

    @property
    def upper(self) -> np.ndarray:
        return self.origin + self.spacing * (np.array(self.shape) - 1)

    def sdf(self, points: np.ndarray) -> np.ndarray:
        """Trilinear signed distance at ``points`` (n, 3) -> (n,), m."""
        pts = np.ascontiguousarray(points, dtype=np.float64).reshape(-1, 3)
        out = np.empty(pts.shape[0], dtype=np.float64)
        esdf_lookup(self.values, self.origin, self.spacing, pts, out)
        return out


@nb.njit(cache=True, fastmath=False, inline="always")
def esdf_point(values, origin, spacing, x, y, z):
    """Trilinear ESDF value at one point.

    Outside the grid the value at the nearest grid point plus the distance to it is
    returned, an upper bound that never reports a false collision.
    """
    nx, ny, nz = values.shape
    inv = 1.0 / spacing
    gx = (x - origin[0]) * inv
    gy = (y - origin[1]) * inv
    gz = (z - origin[2]) * inv
    cx = min(max(gx, 0.0), nx - 1.0)
    cy = min(max(gy, 0.0), ny - 1.0)
    cz = min(max(gz, 0.0), nz - 1.0)
    outside = np.sqrt((gx - cx) ** 2 + (gy - cy) ** 2 + (gz - cz) ** 2) * spacing
    i = min(int(cx), nx - 2)
    j = min(int(cy), ny - 2)
    k = min(int(cz), nz - 2)
    fx = cx - i
    fy = cy - j
    fz = cz - k
    c00 = values[i, j, k] * (1 - fx) + values[i + 1, j, k] * fx
    c10 = values[i, j + 1, k] * (1 - fx) + values[i + 1, j + 1, k] * fx
    c01 = values[i, j, k + 1] * (1 - fx) + values[i + 1, j, k + 1] * fx
    c11 = values[i, j + 1, k + 1] * (1 - fx) + values[i + 1, j + 1, k + 1] * fx
    c0 = c00 * (1 - fy) + c10 * fy
    c1 = c01 * (1 - fy) + c11 * fy
    return c0 * (1 - fz) + c1 * fz + outside


@nb.njit(cache=True, parallel=True)
def esdf_lookup(values, origin, spacing, points, out):
    for n in nb.prange(points.shape[0]):
        out[n] = esdf_point(values, origin, spacing, points[n, 0], points[n, 1], points[n, 2])


@nb.njit(cache=True, inline="always")
def _cylinder_distance(columns, c, x, y, z):
    """Exact signed distance from a point to the capped vertical cylinder ``columns[c]``."""
    dr = np.sqrt((x - columns[c, 0]) ** 2 + (y - columns[c, 1]) ** 2) - columns[c, 2]
    dz = max(columns[c, 3] - z, z - columns[c, 4])
    if dr > 0.0 or dz > 0.0:
        return np.sqrt(max(dr, 0.0) ** 2 + max(dz, 0.0) ** 2)
    return max(dr, dz)


@nb.njit(cache=True, inline="always")
def column_distance(columns, x, y, z):
    """Exact signed distance from a point to a union of capped vertical cylinders.

    ``columns`` rows are ``[x, y, radius, z_min, z_max]``.
    """
    best = np.inf
    for c in range(columns.shape[0]):
        d = _cylinder_distance(columns, c, x, y, z)
        if d < best:
            best = d
    return best


# Slack of the bounds that skip columns, m: far above the rounding of a distance, far
# below any length that matters.
_SKIP_SLACK = 1e-9


@nb.njit(cache=True, inline="always")
def first_row_from(xs, x):
    """The first index of ``xs`` (a layout's x, sorted) whose value is not below ``x``
    (binary search; the length when there is none)."""
    lo, hi = 0, xs.shape[0]
    while lo < hi:
        mid = (lo + hi) // 2
        if xs[mid] < x:
            lo = mid + 1
        else:
            hi = mid
    return lo


@intrinsic
def _prefetch(typingctx, array, index):
    """Ask the CPU to bring ``array.flat[index]`` into its second-level cache (a hint: no
    load, no fault, nothing changes if it is ignored)."""

    def codegen(context, builder, signature, args):
        data = context.make_array(signature.args[0])(context, builder, args[0]).data
        ptr = builder.gep(data, [args[1]])
        if getattr(ptr.type, "is_opaque", False):
            name = "llvm.prefetch.p0"
        else:  # typed pointers (older LLVM)
            ptr = builder.bitcast(ptr, ir.IntType(8).as_pointer())
            name = "llvm.prefetch.p0i8"
        i32 = ir.IntType(32)
        fnty = ir.FunctionType(ir.VoidType(), [ptr.type, i32, i32, i32])
        fn = cgutils.get_or_insert_function(builder.module, fnty, name)
        # read, locality 2 (L2 and up: a layout is too large for L1 next to its own), data
        builder.call(fn, [ptr, i32(0), i32(2), i32(1)])
        return context.get_dummy_value()

    return types.void(array, types.intp), codegen


# At most this many cache lines (64 B) of a layout are prefetched: 16 kB, a quarter of
# the second-level cache of a small core, so a layout of thousands of columns does not
# evict what the current world reads.
_PREFETCH_LINES = 256


@nb.njit(cache=True, inline="always")
def prefetch_layout(columns, g):
    """Prefetch layout ``g`` of ``columns`` (L, ., .), e.g. the packed columns (L, 3, C),
    up to 16 kB of it.

    Per-world layouts (4096 of 100 columns: 10 MB packed) do not stay in the caches from
    one step to the next, and a kernel that reads one world's columns after the other
    waits for each world's first rows; prefetched a couple of worlds ahead, they are there.
    """
    per = columns.shape[1] * columns.shape[2]
    base = g * per
    for offset in range(0, min(per, _PREFETCH_LINES * 8), 8):  # 8 float64 a line
        _prefetch(columns, base + offset)


@nb.njit(cache=True, inline="always")
def sorted_column_distance(columns, max_radius, x, y, z):
    """:func:`column_distance` of ``columns`` sorted by x, the same value, from far fewer
    columns: they are visited outward from the point's x, nearer gap in x first, and the
    walk stops once the gap less ``max_radius`` (no row's radius is larger) exceeds the
    nearest distance found, since every column beyond is farther. A visited column is
    skipped without a square root when its centre is too far across to be nearer.
    :func:`packed_column_distance` is the same walk over a packed layout.
    """
    n = columns.shape[0]
    lo = first_row_from(columns[:, 0], x)
    best = np.inf
    left, right = lo - 1, lo
    while left >= 0 or right < n:
        if right >= n or (left >= 0 and x - columns[left, 0] <= columns[right, 0] - x):
            c = left
            gap = x - columns[left, 0]
            left -= 1
        else:
            c = right
            gap = columns[right, 0] - x
            right += 1
        # A surface is at least (gap in x - radius) away; this gap is the smaller front's.
        if gap - max_radius > best + _SKIP_SLACK:
            break
        reach = best + columns[c, 2] + _SKIP_SLACK
        dx = x - columns[c, 0]
        dy = y - columns[c, 1]
        if reach > 0.0 and dx * dx + dy * dy >= reach * reach:
            continue
        d = _cylinder_distance(columns, c, x, y, z)
        if d < best:
            best = d
    return best


@nb.njit(cache=True, inline="always")
def packed_column_distance(packed, zspan, max_radius, x, y, z):
    """:func:`sorted_column_distance` of a packed layout whose columns share one height
    range: ``packed`` (3, C) its x, y and radius rows sorted by x, ``zspan`` (2,) their
    z_min and z_max (:func:`pack_layout`). The same walk and the same arithmetic, term
    for term, so the same value, from 24 B a column instead of 40."""
    xs, ys, rs = packed[0], packed[1], packed[2]
    n = xs.shape[0]
    lo = first_row_from(xs, x)
    dz = max(zspan[0] - z, z - zspan[1])  # every column's, as _cylinder_distance has it
    best = np.inf
    left, right = lo - 1, lo
    while left >= 0 or right < n:
        if right >= n or (left >= 0 and x - xs[left] <= xs[right] - x):
            c = left
            gap = x - xs[left]
            left -= 1
        else:
            c = right
            gap = xs[right] - x
            right += 1
        if gap - max_radius > best + _SKIP_SLACK:
            break
        rad = rs[c]
        reach = best + rad + _SKIP_SLACK
        dx = x - xs[c]
        dy = y - ys[c]
        if reach > 0.0 and dx * dx + dy * dy >= reach * reach:
            continue
        dr = np.sqrt((x - xs[c]) ** 2 + (y - ys[c]) ** 2) - rad
        if dr > 0.0 or dz > 0.0:
            d = np.sqrt(max(dr, 0.0) ** 2 + max(dz, 0.0) ** 2)
        else:
            d = max(dr, dz)
        if d < best:
            best = d
    return best


@nb.njit(cache=True, parallel=True)
def column_sdf(columns, points, out):
    """Exact signed distance of ``points`` (n, 3) to the union of ``columns``."""
    for n in nb.prange(points.shape[0]):
        out[n] = column_distance(columns, points[n, 0], points[n, 1], points[n, 2])


@dataclass
class World:
    """A world: bounds, an ESDF of its obstacles, optional primitives and its tracks.

    World plugins subclass this and fill the fields in their constructor.
    """

    name: str
    bounds_lo: np.ndarray  # (3,) m; bounds_lo[2] is the floor
    bounds_hi: np.ndarray  # (3,) m
    esdf: Esdf
    tracks: dict[str, Track]
    track: Track | None  # the selected track; None for random tracks (track: random)
    columns: np.ndarray | None = None  # (k, 5) [x, y, radius, z_min, z_max] vertical cylinders
    mesh: object | None = None  # trimesh.Trimesh of the obstacles, for drawing
    extras: dict = field(default_factory=dict)

    # A world that can give every parallel world a layout of its own
    # (``world.layouts=per_world``) sets this and implements :meth:`draw_layouts`.
    procedural: ClassVar[bool] = False
    # The fields of its ``params`` that :meth:`draw_layouts` reads at every draw, so that
    # changing them changes the layouts drawn next (``train.curriculum``).
    layout_params: ClassVar[tuple[str, ...]] = ()

    @property
    def max_columns(self) -> int:
        """The most columns one drawn layout holds (a procedural world's bound)."""
        return 0 if self.columns is None else len(self.columns)

    def draw_layouts(self, batch: WorldBatch, worlds: np.ndarray, seeds: np.ndarray) -> None:
        """Fresh layouts for ``worlds`` from ``seeds``, into ``batch.columns`` (and
        ``n_columns``) at those worlds' layout rows, kept clear of their tracks in
        ``batch``; raises ``ConfigError`` naming the parameter to relax when they do not
        fit. Only procedural worlds implement it."""
        raise ConfigError(
            f"world {self.name!r} has one fixed layout; world.layouts=per_world needs a "
            f"world that draws layouts (random_columns, forest)"
        )

    @property
    def has_primitives(self) -> bool:
        return self.columns is not None and len(self.columns) > 0

    @cached_property
    def has_obstacles(self) -> bool:
        """Whether anything stands in the world: its distance field is not constant."""
        return bool(np.ptp(self.esdf.values) > 0.0)

    def sdf(self, points: np.ndarray) -> np.ndarray:
        """Signed distance (m, negative inside) from ``points`` (n, 3) to the obstacles."""
        return self.esdf.sdf(points)

    def inside_bounds(self, points: np.ndarray, radius: float = 0.0) -> np.ndarray:
        """True where a sphere of ``radius`` at each point lies inside the bounds."""
        p = np.asarray(points, dtype=np.float64).reshape(-1, 3)
        return np.all((p - radius > self.bounds_lo) & (p + radius < self.bounds_hi), axis=1)

    def validate_track(
        self, track: Track | None, agent_radius: float, n_agents: int, where: str
    ) -> None:
        """Refuse a track whose waypoints or starts are in or too close to obstacles.

        Random tracks (``track`` None) are drawn clear of the obstacles instead.
        """
        if track is None:
            return
        if len(track.waypoints) == 0:
            raise ConfigError(f"{where}: track {track.name!r} has no waypoints")
        for k, w in enumerate(track.waypoints):
            n = np.asarray(w.normal, dtype=np.float64)
            if not (
                np.all(np.isfinite(w.position))
                and w.radius > 0.0
                and abs(np.linalg.norm(n) - 1.0) < 1e-6
            ):
                raise ConfigError(
                    f"{where}: waypoint {k} of track {track.name!r} needs a finite position, "
                    f"a radius > 0 m and a unit normal; got position "
                    f"{np.round(w.position, 3).tolist()}, radius {w.radius}, normal "
                    f"{np.round(n, 3).tolist()}"
                )
        if n_agents > len(track.starts):
            raise ConfigError(
                f"{where}: track {track.name!r} has start positions for "
                f"{len(track.starts)} agents, {n_agents} requested"
            )
        starts = track.starts[:n_agents]
        d = self.sdf(starts)
        inside = self.inside_bounds(starts, agent_radius)
        for i in range(n_agents):
            if d[i] < 2.0 * agent_radius or not inside[i]:
                raise ConfigError(
                    f"{where}: start {i} of track {track.name!r} at "
                    f"{np.round(starts[i], 3).tolist()} is {d[i]:.3f} m from an obstacle or "
                    f"outside the bounds; it must be at least {2 * agent_radius:.3f} m clear "
                    f"and inside the bounds"
                )
        for i in range(n_agents):
            for j in range(i + 1, n_agents):
                gap = float(np.linalg.norm(starts[i] - starts[j]))
                if gap < 2.0 * agent_radius:
                    raise ConfigError(
                        f"{where}: starts {i} and {j} of track {track.name!r} are "
                        f"{gap:.3f} m apart; they must be at least two agent radii "
                        f"({2 * agent_radius:.3f} m) apart"
                    )
        wd = self.sdf(track.positions)
        winside = self.inside_bounds(track.positions, agent_radius)
        for k, w in enumerate(track.waypoints):
            if wd[k] < 2.0 * agent_radius or not winside[k]:
                raise ConfigError(
                    f"{where}: waypoint {k} of track {track.name!r} at "
                    f"{np.round(w.position, 3).tolist()} is {wd[k]:.3f} m from an obstacle or "
                    f"outside the bounds; it must be at least {2 * agent_radius:.3f} m clear"
                )


@dataclass(eq=False)
class WorldBatch:
    """Every parallel world's obstacles, bounds and track, as batched arrays.

    ``layout[w]`` is world ``w``'s row of the layout arrays (``columns``, ``grids``,
    bounds): one row for all worlds (``world.layouts=shared``, the thesis's setup) or one
    per world. Obstacle distances come from the layout's ESDF grid when ``grids`` has
    rows, else exactly from its columns. Tracks are per world: the first
    ``n_waypoints[w]`` of the ``K`` rows; the rows after repeat the last waypoint.
    """

    layout: np.ndarray  # (W,) int64, each world's layout row
    # (L, C, 5) [x, y, radius, z_min, z_max]; unused rows: radius 0, far. Without grids
    # each layout's rows are sorted by x (the scene sorts what it draws).
    columns: np.ndarray
    n_columns: np.ndarray  # (L,) int64, columns in use per layout
    max_radius: np.ndarray  # (L,) largest column radius per layout, m
    # What the exact distance and the LiDAR's column tracer read of ``columns``, made
    # with them (:func:`pack_layout`): (L, 3, C) each layout's x, y and radius rows, and
    # (L, 2) the z_min and z_max its columns share (NaN when they differ).
    packed: np.ndarray
    zspan: np.ndarray
    grids: np.ndarray  # (L, nx, ny, nz) float32 ESDF per layout, m; (0, 2, 2, 2): exact columns
    grid_origin: np.ndarray  # (3,) m, node (0, 0, 0) of every grid
    grid_spacing: float  # m
    bounds_lo: np.ndarray  # (L, 3) m
    bounds_hi: np.ndarray  # (L, 3) m
    wp_position: np.ndarray  # (W, K, 3) m
    wp_normal: np.ndarray  # (W, K, 3) unit
    wp_radius: np.ndarray  # (W, K) m
    n_waypoints: np.ndarray  # (W,) int64
    starts: np.ndarray  # (W, A, 3) m
    start_centre: np.ndarray  # (W, 3) m, centre of the track's whole start formation
    start_yaw: np.ndarray  # (W,) rad
    layout_seed: np.ndarray  # (W,) int64, seed of the world's layout; -1: the world's own
    track_seed: np.ndarray  # (W,) int64, seed of the world's random track; -1: a named one
    per_world: bool = False  # every world has a layout row of its own

    @property
    def exact(self) -> bool:
        """Whether obstacle distances are exact (columns) rather than read from grids."""
        return self.grids.shape[0] == 0

    def obstacle_distance(self, worlds: np.ndarray, points: np.ndarray) -> np.ndarray:
        """Signed distance (m) of ``points`` (n, m, 3) to the obstacles of ``worlds`` (n,)."""
        pts = np.ascontiguousarray(points, dtype=np.float64)
        out = np.empty(pts.shape[:2])
        _batch_distance(
            self.layout, self.packed, self.zspan, self.columns, self.max_radius, self.grids,
            self.grid_origin, self.grid_spacing, np.asarray(worlds, dtype=np.int64), pts, out,
        )  # fmt: skip
        return out

    def inside_bounds(self, worlds: np.ndarray, points: np.ndarray, radius: float) -> np.ndarray:
        """True where a sphere of ``radius`` at ``points`` (n, m, 3) lies inside the bounds."""
        g = self.layout[np.asarray(worlds, dtype=np.int64)]
        lo = self.bounds_lo[g][:, None]
        hi = self.bounds_hi[g][:, None]
        return np.all((points - radius > lo) & (points + radius < hi), axis=-1)

    def world_columns(self, w: int) -> np.ndarray:
        """The columns in use in world ``w`` (k, 5)."""
        g = int(self.layout[w])
        return self.columns[g, : int(self.n_columns[g])]

    def track_of(self, w: int) -> Track:
        """World ``w``'s track as a :class:`Track`."""
        k = int(self.n_waypoints[w])
        waypoints = [
            Waypoint(self.wp_position[w, i].copy(), self.wp_normal[w, i].copy(),
                     float(self.wp_radius[w, i]))
            for i in range(k)
        ]  # fmt: skip
        name = "random" if self.track_seed[w] >= 0 else "track"
        return Track(name, waypoints, self.starts[w].copy(), float(self.start_yaw[w]))


@nb.njit(cache=True, inline="always")
def pack_layout(columns, g, packed, zspan):
    """Layout ``g`` of ``columns`` (L, C, 5) into ``packed`` (L, 3, C), its x, y and
    radius rows, and ``zspan`` (L, 2), the z_min and z_max of all its rows, NaN when they
    are not all the same: what the exact distance and the column tracer read, 24 B a
    column instead of 40, and the height test once per point instead of once per column
    (every layout drawn per world spans one height range)."""
    n = columns.shape[1]
    flat = True
    z0, z1 = (columns[g, 0, 3], columns[g, 0, 4]) if n > 0 else (0.0, 0.0)
    for i in range(n):
        packed[g, 0, i] = columns[g, i, 0]
        packed[g, 1, i] = columns[g, i, 1]
        packed[g, 2, i] = columns[g, i, 2]
        if columns[g, i, 3] != z0 or columns[g, i, 4] != z1:
            flat = False
    zspan[g, 0] = z0 if flat else np.nan
    zspan[g, 1] = z1 if flat else np.nan


@nb.njit(cache=True, parallel=True)
def pack_layouts(columns, rows, packed, zspan):
    """:func:`pack_layout` of layouts ``rows``."""
    for j in nb.prange(rows.shape[0]):
        pack_layout(columns, rows[j], packed, zspan)


def packed_columns(columns: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``packed`` and ``zspan`` (see :class:`WorldBatch`) of every layout of ``columns``
    (L, C, 5), sorted by x."""
    L, C = columns.shape[0], columns.shape[1]
    packed, zspan = np.empty((L, 3, C)), np.empty((L, 2))
    pack_layouts(columns, np.arange(L, dtype=np.int64), packed, zspan)
    return packed, zspan


@nb.njit(cache=True, parallel=True)
def sort_layouts(columns, rows, max_radius, packed, zspan):
    """Sort the columns of layouts ``rows`` by x in place, write each one's largest
    radius into ``max_radius`` and pack it (:func:`pack_layout`): what
    :func:`sorted_column_distance` reads. (Rows of equal x are the parked, identical
    ones, so the order among them does not matter.)"""
    n_cols = columns.shape[1]
    for j in nb.prange(rows.shape[0]):
        cols = columns[rows[j]]
        order = np.argsort(cols[:, 0])
        scratch = np.empty((n_cols, 5))
        largest = 0.0
        for i in range(n_cols):
            for d in range(5):
                scratch[i, d] = cols[order[i], d]
            largest = max(largest, scratch[i, 2])
        cols[:] = scratch
        max_radius[rows[j]] = largest
        pack_layout(columns, rows[j], packed, zspan)


@nb.njit(cache=True, inline="always")
def obstacle_distance(
    layout, packed, zspan, columns, max_radius, grids, origin, spacing, w, x, y, z
):
    """Signed distance of a point of world ``w`` to its obstacles, m: trilinear in its
    layout's grid when there are grids, else exact to its columns (sorted by x), read
    packed when they share one height range."""
    g = layout[w]
    if grids.shape[0] > 0:
        return esdf_point(grids[g], origin, spacing, x, y, z)
    if np.isnan(zspan[g, 0]):
        return sorted_column_distance(columns[g], max_radius[g], x, y, z)
    return packed_column_distance(packed[g], zspan[g], max_radius[g], x, y, z)


@nb.njit(cache=True, inline="always")
def prefetch_ahead(layout, packed, w):
    """Prefetch the packed layout of world ``w + 2`` when it is not world ``w``'s
    (:func:`prefetch_layout`): a kernel that walks the worlds in order then finds each
    world's columns in the caches instead of waiting for the binary search's chain of
    misses."""
    if w + 2 < layout.shape[0] and layout[w + 2] != layout[w]:
        prefetch_layout(packed, layout[w + 2])


@nb.njit(cache=True, parallel=True)
def _batch_distance(
    layout, packed, zspan, columns, max_radius, grids, origin, spacing, worlds, points, out
):
    for j in nb.prange(worlds.shape[0]):
        for i in range(points.shape[1]):
            out[j, i] = obstacle_distance(
                layout, packed, zspan, columns, max_radius, grids, origin, spacing,
                worlds[j], points[j, i, 0], points[j, i, 1], points[j, i, 2],
            )  # fmt: skip

"""What every world provides: bounds, an ESDF, optional primitives, and tracks.

Frames and units: world frame, x forward, y left, z up (thesis section 3.3); metres.
The floor is the bottom face of the bounds: touching it or leaving the bounds is a
collision, as is an ESDF value below the agent radius.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from functools import cached_property
from typing import TYPE_CHECKING

import numba as nb
import numpy as np

from swarmkit.core.errors import ConfigError

if TYPE_CHECKING:
    import trimesh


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
def column_distance(columns, x, y, z):
    """Exact signed distance from a point to a union of capped vertical cylinders.

    ``columns`` rows are ``[x, y, radius, z_min, z_max]``.
    """
    best = np.inf
    for c in range(columns.shape[0]):
        dr = np.sqrt((x - columns[c, 0]) ** 2 + (y - columns[c, 1]) ** 2) - columns[c, 2]
        dz = max(columns[c, 3] - z, z - columns[c, 4])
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


def columns_mesh(columns: np.ndarray, sections: int = 24) -> trimesh.Trimesh:
    """A ``trimesh.Trimesh`` of capped vertical cylinders, for drawing column worlds.

    One template cylinder is scaled and moved with numpy, so a few hundred columns
    cost milliseconds; the ESDF of such worlds comes from :func:`column_sdf`, not
    from this mesh.
    """
    import trimesh

    cols = np.asarray(columns, dtype=np.float64).reshape(-1, 5)
    if len(cols) == 0:
        return trimesh.Trimesh(np.zeros((0, 3)), np.zeros((0, 3), dtype=np.int64))
    unit = trimesh.creation.cylinder(radius=1.0, height=1.0, sections=sections)
    v0 = unit.vertices  # z in [-0.5, 0.5]
    f0 = unit.faces
    n, nv = len(cols), len(v0)
    verts = np.empty((n, nv, 3))
    verts[:, :, 0] = cols[:, None, 0] + cols[:, None, 2] * v0[None, :, 0]
    verts[:, :, 1] = cols[:, None, 1] + cols[:, None, 2] * v0[None, :, 1]
    mid = 0.5 * (cols[:, 3] + cols[:, 4])
    height = cols[:, 4] - cols[:, 3]
    verts[:, :, 2] = mid[:, None] + height[:, None] * v0[None, :, 2]
    faces = f0[None, :, :] + nv * np.arange(n)[:, None, None]
    return trimesh.Trimesh(verts.reshape(-1, 3), faces.reshape(-1, 3), process=False)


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
    track: Track  # the selected track
    columns: np.ndarray | None = None  # (k, 5) [x, y, radius, z_min, z_max] vertical cylinders
    mesh: object | None = None  # trimesh.Trimesh of the obstacles, for drawing
    extras: dict = field(default_factory=dict)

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

    def validate_track(self, track: Track, agent_radius: float, n_agents: int, where: str) -> None:
        """Refuse a track whose waypoints or starts are in or too close to obstacles."""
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

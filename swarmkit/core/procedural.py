"""Per-world layouts and random tracks: their parameters, seeds and the track kernel.

Every draw comes from its own 64-bit seed through a splitmix64 stream, so a layout or a
track depends on its seed alone: not on the thread that draws it, the order of the
worlds, or the machine. Training draws its seeds below :data:`HELD_OUT_START`; seeds
from there on are reserved for evaluation on layouts no training has seen.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Literal

import numba as nb
import numpy as np

from swarmkit.core.errors import require
from swarmkit.core.world import column_distance, esdf_point

# Layout and track seeds from here on are held out: evaluation only, refused in training.
HELD_OUT_START = 1_000_000_000


@dataclass
class LayoutParams:
    """How the parallel worlds get their obstacles (keys of the ``world`` config)."""

    layouts: Literal["shared", "per_world"] = "shared"  # one layout for all, or one per world
    regenerate_every: int = 1  # episodes of a world between fresh layouts (per_world)
    layout_seed: int | None = None  # null: the training stream; an int: draws seed, seed+1 ...

    def __post_init__(self) -> None:
        require(
            self.regenerate_every >= 1,
            "regenerate_every",
            self.regenerate_every,
            "must be at least 1 (episodes of a world between fresh layouts)",
        )
        require(
            self.layout_seed is None or self.layout_seed >= 0,
            "layout_seed",
            self.layout_seed,
            "must be null (the training stream) or a seed >= 0",
        )


@dataclass
class RandomTrackParams:
    """``world.track=random``: a start formation and waypoints drawn per world and episode."""

    n_waypoints: tuple[int, int] = (1, 4)  # count, fewest and most waypoints
    segment_length: tuple[float, float] = (4.0, 8.0)  # m, shortest and longest segment
    max_turn: float = 60.0  # deg, largest change of heading at a waypoint
    waypoint_radius: float = 1.5  # m, tolerance alpha_wp of every waypoint (section 3.2)
    height: tuple[float, float] = (1.5, 1.5)  # m, lowest and highest flight height
    clearance: float = 1.0  # m from a fixed obstacle to a start or a waypoint centre
    bounds_clearance: float = 1.0  # m from the bounds to a start or a waypoint disk
    spacing: float = 1.5  # m between neighbouring starts of the formation
    max_tries: int = 200  # draws of one track before giving up with an error

    def __post_init__(self) -> None:
        lo, hi = self.n_waypoints
        require(1 <= lo <= hi, "n_waypoints", list(self.n_waypoints), "needs 1 <= fewest <= most")
        a, b = self.segment_length
        require(0 < a <= b, "segment_length", [a, b], "needs 0 < shortest <= longest (m)")
        require(0 <= self.max_turn <= 180, "max_turn", self.max_turn, "must lie in [0, 180] deg")
        require(self.waypoint_radius > 0, "waypoint_radius", self.waypoint_radius, "must be > 0 m")
        h0, h1 = self.height
        require(0 < h0 <= h1, "height", list(self.height), "needs 0 < lowest <= highest (m)")
        require(self.clearance >= 0, "clearance", self.clearance, "must be >= 0 m")
        bc = self.bounds_clearance
        require(bc >= 0, "bounds_clearance", bc, "must be >= 0 m")
        require(self.spacing > 0, "spacing", self.spacing, "must be > 0 m")
        require(self.max_tries >= 1, "max_tries", self.max_tries, "must be at least 1")


@dataclass
class WorldOptions:
    """The keys of the ``world`` config that the simulation reads, not the world plugin."""

    layout: LayoutParams = field(default_factory=LayoutParams)
    random_track: RandomTrackParams = field(default_factory=RandomTrackParams)


GENERIC_WORLD_KEYS = ("layouts", "regenerate_every", "layout_seed", "random_track")

_GOLDEN = np.uint64(0x9E3779B97F4A7C15)
_MIX1 = np.uint64(0xBF58476D1CE4E5B9)
_MIX2 = np.uint64(0x94D049BB133111EB)
_TO_UNIT = 1.0 / 9007199254740992.0  # 2^-53


@nb.njit(cache=True, inline="always")
def _next(s):
    """splitmix64: advance the one-element uint64 state ``s`` and return 64 random bits."""
    s[0] += _GOLDEN
    z = s[0]
    z = (z ^ (z >> np.uint64(30))) * _MIX1
    z = (z ^ (z >> np.uint64(27))) * _MIX2
    return z ^ (z >> np.uint64(31))


@nb.njit(cache=True, inline="always")
def uniform(s, lo, hi):
    """A float uniform in [lo, hi) from the stream ``s``."""
    return lo + (hi - lo) * (float(_next(s) >> np.uint64(11)) * _TO_UNIT)


@nb.njit(cache=True, inline="always")
def integer(s, lo, hi):
    """An integer uniform in [lo, hi] (both included) from the stream ``s``."""
    return lo + int(_next(s) % np.uint64(hi - lo + 1))


@nb.njit(cache=True, inline="always")
def stream(seed, salt):
    """A fresh stream for ``seed``; ``salt`` separates the draws of one seed (layout, track)."""
    s = np.empty(1, dtype=np.uint64)
    s[0] = np.uint64(seed) * np.uint64(0xD1B54A32D192ED03) + np.uint64(salt)
    _next(s)
    return s


# -- random tracks --------------------------------------------------------------------------


@nb.njit(cache=True, inline="always")
def _obstacle_distance(columns, grid, origin, spacing, x, y, z):
    """Distance to the fixed obstacles: exact to ``columns``, trilinear in ``grid``."""
    d = column_distance(columns, x, y, z) if columns.shape[0] > 0 else np.inf
    if grid.shape[0] >= 2:
        d = min(d, esdf_point(grid, origin, spacing, x, y, z))
    return d


@nb.njit(cache=True, inline="always")
def _inside(x, y, z, lo, hi, margin, vertical):
    """Whether a point lies ``margin`` inside the bounds across and ``vertical`` above the
    floor and below the ceiling, m."""
    return (
        x - margin > lo[0]
        and y - margin > lo[1]
        and z - vertical > lo[2]
        and x + margin < hi[0]
        and y + margin < hi[1]
        and z + vertical < hi[2]
    )


@nb.njit(cache=True, inline="always")
def _reaches_inside(px, py, dx, dy, t0, t1, lo, hi, margin):
    """Whether some point ``p + t d``, t in [t0, t1], lies ``margin`` inside the bounds
    across (the slab test; d a unit vector in the horizontal plane)."""
    for a, b, o, v in (
        (lo[0] + margin, hi[0] - margin, px, dx),
        (lo[1] + margin, hi[1] - margin, py, dy),
    ):
        if abs(v) < 1e-12:
            if not a < o < b:
                return False
            continue
        ta, tb = (a - o) / v, (b - o) / v
        t0 = max(t0, min(ta, tb))
        t1 = min(t1, max(ta, tb))
    return t0 <= t1


@nb.njit(cache=True)
def draw_track(
    seed,
    formation,  # (A, 2) start offsets [forward, left] from the formation centre, m
    wp_count,  # (2,) int64: fewest and most waypoints
    segment,  # (2,) float64: shortest and longest segment, m
    max_turn,  # rad, largest change of heading at a waypoint
    wp_radius,  # m, tolerance of every waypoint
    height,  # (2,) float64: lowest and highest flight height, m
    clearance,  # m from a fixed obstacle to a start or a waypoint centre
    bounds_clearance,  # m from the bounds to a start or a waypoint disk
    lo,  # (3,) bounds, m
    hi,  # (3,)
    columns,  # (C, 5) fixed columns to keep clear of (C may be 0)
    grid,  # ESDF of fixed obstacles, (nx, ny, nz); a (1, 1, 1) array when there is none
    origin,
    grid_spacing,
    max_tries,
    out_pos,  # (K_max, 3)
    out_normal,  # (K_max, 3)
    out_radius,  # (K_max,)
    out_starts,  # (A, 3)
    out_centre,  # (3,) the formation's centre
):
    """One random track into the outputs; returns (waypoint count, start yaw), count 0
    when no draw of ``max_tries`` fits.

    The formation centre is uniform in the bounds with a uniform heading; each segment
    turns by at most ``max_turn`` and has a length in ``segment``; the first leaves along
    the formation's heading. Starts and waypoint
    centres keep ``clearance`` from the fixed obstacles; starts lie ``bounds_clearance``
    inside the bounds, waypoints that plus their radius from the walls. Normals bisect
    the incoming and outgoing directions (the last one: incoming), as the named tracks'.
    """
    s = stream(seed, 2)
    k_max = out_pos.shape[0]
    n_agents = formation.shape[0]
    for _ in range(max_tries):
        # The formation: redrawn where it fits, then the waypoints one by one, each redrawn
        # up to max_tries times before the whole track starts again.
        placed = False
        for _ in range(max_tries):
            cx = uniform(s, lo[0], hi[0])
            cy = uniform(s, lo[1], hi[1])
            cz = uniform(s, height[0], height[1])
            yaw = uniform(s, -np.pi, np.pi)
            fx, fy = np.cos(yaw), np.sin(yaw)
            placed = True
            for i in range(n_agents):
                x = cx + formation[i, 0] * fx - formation[i, 1] * fy
                y = cy + formation[i, 0] * fy + formation[i, 1] * fx
                out_starts[i, 0] = x
                out_starts[i, 1] = y
                out_starts[i, 2] = cz
                if not _inside(x, y, cz, lo, hi, bounds_clearance, bounds_clearance) or (
                    _obstacle_distance(columns, grid, origin, grid_spacing, x, y, cz) < clearance
                ):
                    placed = False
                    break
            if placed:
                break
        if not placed:
            continue
        out_centre[0] = cx
        out_centre[1] = cy
        out_centre[2] = cz
        n_wp = integer(s, wp_count[0], wp_count[1])
        heading = yaw
        px, py = cx, cy
        wall = bounds_clearance + wp_radius
        # The first segment keeps the formation's heading, so only its length is drawn:
        # when no length keeps its disk off the walls, the tries would all fail.
        if not _reaches_inside(cx, cy, fx, fy, segment[0], segment[1], lo, hi, wall):
            continue
        ok = True
        for k in range(n_wp):
            found = False
            for _ in range(max_tries):
                turn = uniform(s, -max_turn, max_turn) if k > 0 else 0.0
                length = uniform(s, segment[0], segment[1])
                z = uniform(s, height[0], height[1])
                x = px + length * np.cos(heading + turn)
                y = py + length * np.sin(heading + turn)
                # The disk keeps its radius from the walls; its height, only
                # bounds_clearance (the thesis's waypoints of radius 1.5 m fly at 1.5 m).
                if _inside(x, y, z, lo, hi, wall, bounds_clearance) and (
                    _obstacle_distance(columns, grid, origin, grid_spacing, x, y, z) >= clearance
                ):
                    found = True
                    break
            if not found:
                ok = False
                break
            heading += turn
            out_pos[k, 0] = x
            out_pos[k, 1] = y
            out_pos[k, 2] = z
            out_radius[k] = wp_radius
            px, py = x, y
        if not ok:
            continue
        ax, ay, az = cx, cy, cz
        for k in range(n_wp):
            ix = out_pos[k, 0] - ax
            iy = out_pos[k, 1] - ay
            iz = out_pos[k, 2] - az
            ni = np.sqrt(ix * ix + iy * iy + iz * iz)
            ix, iy, iz = ix / ni, iy / ni, iz / ni
            ox, oy, oz = ix, iy, iz
            if k + 1 < n_wp:
                ox = out_pos[k + 1, 0] - out_pos[k, 0]
                oy = out_pos[k + 1, 1] - out_pos[k, 1]
                oz = out_pos[k + 1, 2] - out_pos[k, 2]
                no = np.sqrt(ox * ox + oy * oy + oz * oz)
                ox, oy, oz = ox / no, oy / no, oz / no
            bx, by, bz = ix + ox, iy + oy, iz + oz
            nn = np.sqrt(bx * bx + by * by + bz * bz)
            if nn < 1e-9:  # a reversal: fly through along the incoming direction
                bx, by, bz, nn = ix, iy, iz, 1.0
            out_normal[k, 0] = bx / nn
            out_normal[k, 1] = by / nn
            out_normal[k, 2] = bz / nn
            ax, ay, az = out_pos[k, 0], out_pos[k, 1], out_pos[k, 2]
        # Rows past the count repeat the last waypoint, which kernels never reach.
        for k in range(n_wp, k_max):
            for d in range(3):
                out_pos[k, d] = out_pos[n_wp - 1, d]
                out_normal[k, d] = out_normal[n_wp - 1, d]
            out_radius[k] = wp_radius
        return n_wp, yaw
    return 0, 0.0


@nb.njit(cache=True, parallel=True)
def draw_tracks(
    seeds,  # (n,) uint64/int64 one seed per drawn track
    worlds,  # (n,) int64 the world of each
    layout,  # (W,) int64 each world's layout: its row of columns, grids, bounds
    formation,
    wp_count,
    segment,
    max_turn,
    wp_radius,
    height,
    clearance,
    bounds_clearance,
    bounds_lo,  # (L, 3)
    bounds_hi,  # (L, 3)
    columns,  # (L, C, 5) the obstacles to keep clear of (C may be 0)
    grids,  # (L, nx, ny, nz), or (0, 1, 1, 1) without grids
    origin,
    grid_spacing,
    max_tries,
    wp_position,  # (W, K, 3) out
    wp_normal,  # (W, K, 3) out
    wp_radii,  # (W, K) out
    n_waypoints,  # (W,) out
    starts,  # (W, A, 3) out
    start_centre,  # (W, 3) out
    start_yaw,  # (W,) out
):
    """Random tracks for ``worlds``, each from its seed; returns the first failed draw's
    index into ``worlds``, or -1 when every track was placed."""
    none = np.ones((1, 1, 1), dtype=np.float32)
    failed = np.full(seeds.shape[0], False)
    for j in nb.prange(seeds.shape[0]):
        w = worlds[j]
        g = layout[w]
        grid = grids[g] if grids.shape[0] > 0 else none
        n, yaw = draw_track(
            seeds[j], formation, wp_count, segment, max_turn, wp_radius, height, clearance,
            bounds_clearance, bounds_lo[g], bounds_hi[g], columns[g], grid, origin,
            grid_spacing, max_tries, wp_position[w], wp_normal[w], wp_radii[w], starts[w],
            start_centre[w],
        )  # fmt: skip
        n_waypoints[w] = n
        start_yaw[w] = yaw
        failed[j] = n == 0
    for j in range(seeds.shape[0]):
        if failed[j]:
            return j
    return -1

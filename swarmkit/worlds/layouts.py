"""Column layouts drawn by Numba, one per seed, for worlds with a layout of their own.

Columns are placed by rejection sampling against the footprint of the world's track (its
starts and waypoint disks), as the thesis's maps are; random tracks are drawn first,
then the columns around them. A layout depends on its seed alone (see
:mod:`swarmkit.core.procedural`).
"""

from __future__ import annotations

import numba as nb
import numpy as np

from swarmkit.core.errors import ConfigError, ParamError
from swarmkit.core.procedural import integer, stream, uniform
from swarmkit.core.world import WorldBatch

# -- footprints ----------------------------------------------------------------------------


@nb.njit(cache=True, inline="always")
def _segment_distance(px, py, ax, ay, bx, by):
    """Horizontal distance from (px, py) to the segment a-b, m."""
    dx, dy = bx - ax, by - ay
    ll = dx * dx + dy * dy
    u = 0.0
    if ll > 0.0:
        u = min(max(((px - ax) * dx + (py - ay) * dy) / ll, 0.0), 1.0)
    ex, ey = ax + u * dx - px, ay + u * dy - py
    return np.sqrt(ex * ex + ey * ey)


@nb.njit(cache=True)
def footprint(starts, n_starts, wp_pos, wp_normal, wp_radius, n_wp):
    """A track seen from above, once per layout: rows ``[x0, y0, x1, y1, r]``, m.

    A start is the point (x0, y0) (r = 0). A waypoint disk is the segment across its
    normal of half-length ``radius * |cos(tilt)|``, its horizontal extent; a horizontal
    disk is its centre with r its radius, the distance to it being the one to the centre
    less r.
    """
    out = np.zeros((n_starts + n_wp, 5))
    for i in range(n_starts):
        out[i, 0] = out[i, 2] = starts[i, 0]
        out[i, 1] = out[i, 3] = starts[i, 1]
        out[i, 4] = -1.0  # a point
    for k in range(n_wp):
        row = out[n_starts + k]
        nx, ny = wp_normal[k, 0], wp_normal[k, 1]
        nh = np.sqrt(nx * nx + ny * ny)
        half = wp_radius[k]
        if nh > 1e-9:
            tx, ty = -ny / nh, nx / nh
            row[0], row[1] = wp_pos[k, 0] - half * tx, wp_pos[k, 1] - half * ty
            row[2], row[3] = wp_pos[k, 0] + half * tx, wp_pos[k, 1] + half * ty
        else:
            row[0], row[1], row[4] = wp_pos[k, 0], wp_pos[k, 1], half
    return out


@nb.njit(cache=True, inline="always")
def _near_footprint(px, py, fp, radius, clearance):
    """Whether a column of ``radius`` at (px, py) comes within ``clearance`` of the track's
    footprint ``fp`` (:func:`footprint`); stops at the first element that close."""
    for i in range(fp.shape[0]):
        if fp[i, 4] < 0.0:
            d = np.sqrt((px - fp[i, 0]) ** 2 + (py - fp[i, 1]) ** 2)
        elif fp[i, 4] > 0.0:
            d = max(np.sqrt((px - fp[i, 0]) ** 2 + (py - fp[i, 1]) ** 2) - fp[i, 4], 0.0)
        else:
            d = _segment_distance(px, py, fp[i, 0], fp[i, 1], fp[i, 2], fp[i, 3])
        if d - radius < clearance:
            return True
    return False


# -- column layouts -------------------------------------------------------------------------


@nb.njit(cache=True)
def draw_columns(
    seed,
    n_range,  # (2,) int64: fewest and most columns
    radius_range,  # (2,) float64: smallest and largest column radius, m
    area_lo,  # (2,) m
    area_hi,  # (2,) m
    z_lo,
    z_hi,
    clearance,  # m between a column's surface and the track's footprint
    min_spacing,  # m between the axes of two columns (0: any)
    starts,  # (S, 3) the track's starts (the first n_starts are kept clear)
    n_starts,
    wp_pos,  # (K, 3)
    wp_normal,  # (K, 3)
    wp_radius,  # (K,)
    n_wp,
    out,  # (n_max, 5) columns written here, [x, y, radius, z_min, z_max]
):
    """Columns of one layout into ``out``; returns how many, or -1 when they do not fit.

    The count and every radius are drawn from their ranges; positions are uniform in the
    area and rejected when the column's surface comes within ``clearance`` of the track or
    its axis within ``min_spacing`` of a column already placed. Rows past the count are
    parked far away with radius 0, so kernels may read every row.
    """
    s = stream(seed, 1)
    n = integer(s, n_range[0], n_range[1])
    fp = footprint(starts, n_starts, wp_pos, wp_normal, wp_radius, n_wp)
    budget = 200 * max(n, 1) + 10_000
    drawn = 0
    k = 0
    spacing2 = min_spacing * min_spacing
    while k < n and drawn < budget:
        radius = uniform(s, radius_range[0], radius_range[1])
        x = uniform(s, area_lo[0], area_hi[0])
        y = uniform(s, area_lo[1], area_hi[1])
        drawn += 1
        if _near_footprint(x, y, fp, radius, clearance):
            continue
        close = False
        if spacing2 > 0.0:
            for j in range(k):
                if (out[j, 0] - x) ** 2 + (out[j, 1] - y) ** 2 < spacing2:
                    close = True
                    break
        if close:
            continue
        out[k, 0] = x
        out[k, 1] = y
        out[k, 2] = radius
        out[k, 3] = z_lo
        out[k, 4] = z_hi
        k += 1
    for j in range(k, out.shape[0]):
        out[j, 0] = 1e9
        out[j, 1] = 1e9
        out[j, 2] = 0.0
        out[j, 3] = z_lo
        out[j, 4] = z_hi
    return k if k == n else -1


@nb.njit(cache=True, parallel=True)
def draw_column_layouts(
    seeds,  # (n,) one seed per drawn layout
    worlds,  # (n,) int64 the world of each
    layout,  # (W,) int64 each world's row of ``columns``
    n_range,
    radius_range,
    area_lo,
    area_hi,
    z_lo,
    z_hi,
    clearance,
    min_spacing,
    starts,  # (W, A, 3) each world's starts, kept clear
    wp_position,  # (W, K, 3)
    wp_normal,  # (W, K, 3)
    wp_radius,  # (W, K)
    n_waypoints,  # (W,)
    columns,  # (L, C, 5) out
    counts,  # (L,) out: columns in each layout
):
    """Fresh layouts for ``worlds``; returns the index into ``worlds`` of the first
    layout whose columns did not fit, or -1."""
    failed = np.full(seeds.shape[0], False)
    for j in nb.prange(seeds.shape[0]):
        w = worlds[j]
        g = layout[w]
        n = draw_columns(
            seeds[j], n_range, radius_range, area_lo, area_hi, z_lo, z_hi, clearance,
            min_spacing, starts[w], starts.shape[1], wp_position[w], wp_normal[w],
            wp_radius[w], n_waypoints[w], columns[g],
        )  # fmt: skip
        counts[g] = max(n, 0)
        failed[j] = n < 0
    for j in range(seeds.shape[0]):
        if failed[j]:
            return j
    return -1


def as_range(value: float | tuple[float, float]) -> tuple[float, float]:
    """A parameter given as one value or as ``[low, high]``, as (low, high)."""
    if isinstance(value, (tuple, list)):
        return float(value[0]), float(value[1])
    return float(value), float(value)


def check_ranges(p: object, count: str, radius: str) -> None:
    """Refuse a count or radius (one value or ``[low, high]``) that cannot be drawn."""
    n_lo, n_hi = as_range(getattr(p, count))
    if not 0 <= n_lo <= n_hi:
        raise ParamError(count, getattr(p, count), "a count >= 0, or [low, high] with low <= high")
    r_lo, r_hi = as_range(getattr(p, radius))
    if not 0 < r_lo <= r_hi:
        raise ParamError(
            radius, getattr(p, radius), "a radius > 0 m, or [low, high] with 0 < low <= high"
        )


def midpoint(value: float | tuple[float, float]) -> float:
    lo, hi = as_range(value)
    return 0.5 * (lo + hi)


def draw_into(
    batch: WorldBatch,
    worlds: np.ndarray,
    seeds: np.ndarray,
    *,
    n_columns: tuple[int, int],
    radius: tuple[float, float],
    area_lo: tuple[float, float],
    area_hi: tuple[float, float],
    z_range: tuple[float, float],
    clearance: float,
    min_spacing: float,
    count_key: str,
) -> None:
    """Draw the column layouts of ``worlds`` into ``batch``; a ConfigError names
    ``count_key`` and ``clearance`` when a layout's columns do not fit."""
    failed = draw_column_layouts(
        np.asarray(seeds, dtype=np.int64), np.asarray(worlds, dtype=np.int64), batch.layout,
        np.array(n_columns, dtype=np.int64), np.array(radius, dtype=np.float64),
        np.array(area_lo, dtype=np.float64), np.array(area_hi, dtype=np.float64),
        float(z_range[0]), float(z_range[1]), float(clearance), float(min_spacing),
        batch.starts, batch.wp_position, batch.wp_normal, batch.wp_radius, batch.n_waypoints,
        batch.columns, batch.n_columns,
    )  # fmt: skip
    if failed >= 0:
        raise ConfigError(
            f"world.{count_key}: the columns of layout seed {int(seeds[failed])} did not fit "
            f"the area with clearance {clearance} m around the track"
            + (f" and spacing {min_spacing} m" if min_spacing > 0 else "")
            + f"; lower world.{count_key} or world.clearance"
        )

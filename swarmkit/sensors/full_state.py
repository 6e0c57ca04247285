"""Full-state observation with perfect knowledge of the nearest columns (section 4.2.3).

``S_O = [p, v, R(q), p_wp, p_1..p_{n-1}, r_1..r_m]``, dim 18 + 3 (n - 1) + 2 m, every
vector in the world frame. Needs a world made of vertical columns (primitives). With
``neighbour_velocity`` the others' velocities relative to the agent's follow their
positions: 3 (n - 1) more.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Literal

import numba as nb
import numpy as np

from swarmkit.core.errors import ConfigError, require
from swarmkit.core.registry import SENSORS
from swarmkit.core.sensor import Component, Sensor
from swarmkit.core.world import World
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


@SENSORS.register("full_state")
class FullState(Sensor):
    """Position, velocity, attitude, waypoint, neighbours and the m nearest columns.

    Columns are ranked by the horizontal distance from the agent to their surface
    (centre distance minus radius), nearest first; their height span is ignored since the
    columns of section 4.1 are vertical. When the world has fewer than m columns the
    missing slots hold a far-away point straight ahead: ``pad_distance * (cos yaw, sin yaw)``.
    """

    per_world = True

    @dataclass
    class Params:
        n_columns: int = 5  # count, m nearest columns observed (section 4.2.3)
        neighbour_order: Literal["nearest", "index"] = "nearest"  # -, order of the others
        # count, others observed (the nearest ones); null: all others. A fixed count keeps
        # the observation's size when the swarm grows; missing ones are a far point ahead.
        n_neighbours: int | None = None
        # -, also observe each listed other's velocity relative to the agent's own
        neighbour_velocity: bool = False
        pad_distance: float = 50.0  # m, range of the stand-in for a missing column
        neighbour_noise_std: float = 0.0  # m, std of Gaussian noise on each p_j - p_i
        # m, the observed waypoint vector is shortened to this length, its direction kept
        # (null: the whole vector): a policy trained on short segments then sees a far
        # waypoint as one at the longest distance it knows.
        waypoint_range: float | None = None
        # -, the frame of every relative vector of the observation: world, or heading
        # (turned about the vertical with the body's yaw; the position stays absolute)
        frame: Literal["world", "heading"] = "world"

        def __post_init__(self) -> None:
            require(self.frame in FRAMES, "frame", self.frame, "allowed: " + ", ".join(FRAMES))
            r = self.waypoint_range
            require(r is None or r > 0.0, "waypoint_range", r, "must be > 0 m, or null: no limit")
            k = self.n_neighbours
            require(k is None or k >= 0, "n_neighbours", k, "a count >= 0, or null for all")
            require(self.n_columns >= 0, "n_columns", self.n_columns, "must be >= 0")
            require(
                self.neighbour_order in ("nearest", "index"),
                "neighbour_order",
                self.neighbour_order,
                "allowed: nearest, index",
            )
            require(self.pad_distance > 0.0, "pad_distance", self.pad_distance, "must be > 0 m")
            require(
                self.neighbour_noise_std >= 0.0,
                "neighbour_noise_std",
                self.neighbour_noise_std,
                "must be >= 0 m",
            )

    def __init__(self, params: Params, *, world: World, n_agents: int, **context: Any) -> None:
        super().__init__(params, world=world, n_agents=n_agents, **context)
        self.k_neighbours = neighbour_count(params.n_neighbours, self.n_agents)
        m = params.n_columns
        self.components = (
            Component("position", 3, "world", "m"),
            Component("velocity", 3, "world", "m/s", vector=3),
            Component("rotation", 9, "body->world", "-"),  # R(q), row-major
            Component("waypoint", 3, "world", "m", vector=3),  # p_wp - p, 0 when uninformed
            Component("neighbours", 3 * self.k_neighbours, "world", "m", vector=3),  # p_j - p
            *neighbour_velocities(params.neighbour_velocity, self.k_neighbours),
            Component("columns", 2 * m, "world", "m", vector=2),  # column centre xy - p xy
        )
        self._frame = ObservationFrame(self.components, params.frame)
        self.components = self._frame.components
        self.obs_dim = sum(c.size for c in self.components)

    def check_world(self, world: World) -> None:
        if not world.has_primitives:
            raise ConfigError(
                f"sensor=full_state needs a world made of columns (primitives) to observe the "
                f"nearest ones; world {world.name!r} has none. Use sensor=lidar, which casts "
                f"rays through the world's ESDF"
            )
        self._columns = np.ascontiguousarray(world.columns, dtype=np.float64)
        self._counts = np.array([len(self._columns)], dtype=np.int64)
        lo, hi = world.bounds_lo[:2], world.bounds_hi[:2]
        self._no_grid = ColumnGrid.build(self._columns[:0], lo, hi, 0)
        self._grid = ColumnGrid.build(
            self._columns, world.bounds_lo[:2], world.bounds_hi[:2], self.params.n_columns
        )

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
        noise = self.neighbour_noise(rng, n_worlds, p.neighbour_noise_std)
        g = self._grid
        batch = self.worlds
        if batch is not None and batch.per_world:
            # Every world its own columns: no cell grid, each agent ranks all of them.
            columns, counts, g = batch.columns, batch.n_columns, self._no_grid
        else:
            columns, counts = self._columns[None], self._counts
        _full_state_kernel(
            state,
            waypoint,
            informed,
            columns,
            counts,
            self.layout_rows(n_worlds),
            g.lo,
            g.cell,
            g.shape,
            g.offsets,
            g.indices,
            p.n_columns,
            p.neighbour_order == "nearest",
            self.k_neighbours,
            p.neighbour_velocity,
            p.pad_distance,
            noise,
            out,
            np.inf if p.waypoint_range is None else float(p.waypoint_range),
        )
        self._frame.apply(out)


@dataclass(frozen=True)
class ColumnGrid:
    """Per cell of a 2D grid over the world's bounds, the columns that can be among the
    ``m`` nearest to any point of the cell (CSR: ``indices[offsets[i]:offsets[i + 1]]``,
    ascending). Ranking only these gives exactly the brute-force result.

    Why it is exact: for a point x in a cell with centre c and half-diagonal h, every
    column's surface distance s_j(x) is within h of s_j(c), so the m-th smallest distance
    at x is at most d_m(c) + h, and a column among the m nearest at x has
    s_j(c) <= d_m(c) + 2 h. Candidates keep the column order, so ties break by index as
    in the full scan. Points outside the grid scan every column. ``shape`` (0, 0) means
    no grid: with m or fewer columns every one is observed anyway.
    """

    lo: np.ndarray  # (2,) m, the grid's lower xy corner
    cell: float  # m, side of a square cell
    shape: tuple[int, int]  # cells along x and y
    offsets: np.ndarray  # (nx * ny + 1,) int64, cell i = ix * ny + iy
    indices: np.ndarray  # int64 column indices

    MAX_CELLS_PER_SIDE = 64
    MIN_CELL = 0.25  # m

    @classmethod
    def build(cls, columns: np.ndarray, lo: np.ndarray, hi: np.ndarray, m: int) -> ColumnGrid:
        k = columns.shape[0]
        lo = np.asarray(lo, dtype=np.float64)
        extent = np.asarray(hi, dtype=np.float64) - lo
        if k <= m or m == 0 or np.any(extent <= 0):
            empty = np.zeros(1, dtype=np.int64)
            return cls(lo, 1.0, (0, 0), empty, np.zeros(0, dtype=np.int64))
        cell = max(float(extent.max()) / cls.MAX_CELLS_PER_SIDE, cls.MIN_CELL)
        nx, ny = (int(n) for n in np.ceil(extent / cell))
        ix, iy = np.meshgrid(np.arange(nx), np.arange(ny), indexing="ij")
        centres = lo + (np.stack([ix.ravel(), iy.ravel()], axis=1) + 0.5) * cell
        half_diagonal = cell * np.sqrt(0.5)
        offsets = np.zeros(nx * ny + 1, dtype=np.int64)
        chunks = []
        rows = max(1, 4_000_000 // k)  # cells per block, bounding the (cells, k) scratch
        for start in range(0, nx * ny, rows):
            c = centres[start : start + rows]
            s = np.hypot(c[:, None, 0] - columns[:, 0], c[:, None, 1] - columns[:, 1])
            s -= columns[:, 2]
            d_m = np.partition(s, m - 1, axis=1)[:, m - 1]
            # The margin absorbs rounding between this and the kernel's arithmetic.
            keep = s <= (d_m + 2.0 * half_diagonal + 1e-9)[:, None]
            offsets[start + 1 : start + 1 + len(c)] = keep.sum(axis=1)
            chunks.append(np.nonzero(keep)[1])
        np.cumsum(offsets, out=offsets)
        return cls(lo, cell, (nx, ny), offsets, np.concatenate(chunks).astype(np.int64))


WORLDS_PER_BLOCK = 64


@nb.njit(cache=True, parallel=True)
def _full_state_kernel(
    state,
    waypoint,
    informed,
    columns,  # (L, C, 5) each layout's columns
    counts,  # (L,) columns in use per layout
    layout,  # (W,) the layout of each observed world
    grid_lo,
    cell,
    grid_shape,
    offsets,
    indices,
    m,
    nearest,
    k_nb,
    velocities,
    pad,
    noise,
    out,
    reach,  # m, longest observed waypoint vector
):
    n_worlds, n_agents = state.shape[0], state.shape[1]
    o_nb = 18
    o_vel = 18 + 3 * k_nb if velocities else -1
    o_col = 18 + 3 * k_nb * (2 if velocities else 1)
    # Worlds go in blocks so the scratch arrays are allocated once per block.
    n_blocks = (n_worlds + WORLDS_PER_BLOCK - 1) // WORLDS_PER_BLOCK
    for b in nb.prange(n_blocks):
        rel = np.empty((n_agents, 3))
        dist = np.empty(n_agents)
        order = np.empty(n_agents, dtype=np.int64)
        best_d = np.empty(m)
        best_c = np.empty(m, dtype=np.int64)
        for w in range(b * WORLDS_PER_BLOCK, min(n_worlds, (b + 1) * WORLDS_PER_BLOCK)):
            cols = columns[layout[w]]
            n_cols = counts[layout[w]]
            for a in range(n_agents):
                o = out[w, a]
                px, py = state[w, a, 0], state[w, a, 1]
                for d in range(6):
                    o[d] = state[w, a, d]
                qw, qx, qy, qz = state[w, a, 6], state[w, a, 7], state[w, a, 8], state[w, a, 9]
                write_rotation(qw, qx, qy, qz, o, 6)
                write_waypoint(state, waypoint, informed, w, a, o, 15, reach)
                # The far point ahead only when there are slots to pad: the heading's
                # trigonometry would cost more than the rest of the neighbour block.
                pad_x = pad_y = 0.0
                if k_nb > n_agents - 1:
                    yaw = yaw_of(qw, qx, qy, qz)
                    pad_x, pad_y = pad * np.cos(yaw), pad * np.sin(yaw)
                write_neighbours(
                    state, w, a, noise, nearest, rel, dist, order, o, o_nb, k_nb, pad_x, pad_y,
                    o_vel,
                )
                filled = _nearest_columns(
                    cols, n_cols, grid_lo, cell, grid_shape, offsets, indices, px, py, best_d,
                    best_c,
                )  # fmt: skip
                for k in range(filled):
                    c = best_c[k]
                    o[o_col + 2 * k] = cols[c, 0] - px
                    o[o_col + 2 * k + 1] = cols[c, 1] - py
                if filled < m:
                    yaw = yaw_of(qw, qx, qy, qz)
                    for k in range(filled, m):
                        o[o_col + 2 * k] = pad * np.cos(yaw)
                        o[o_col + 2 * k + 1] = pad * np.sin(yaw)


@nb.njit(cache=True, inline="always")
def _nearest_columns(
    columns, n_columns, grid_lo, cell, grid_shape, offsets, indices, px, py, best_d, best_c
):
    """The m = len(best_d) nearest columns to (px, py) by surface distance, nearest first.

    Writes their indices and distances into ``best_c`` and ``best_d``, kept sorted by
    insertion (ties by column index), and returns how many were found (m, or fewer
    when the world has fewer columns). Only the candidates of the point's grid cell are
    ranked; outside the grid (or without one), the first ``n_columns``.
    """
    m = best_d.shape[0]
    if m == 0:
        return 0
    nx, ny = grid_shape
    fx = (px - grid_lo[0]) / cell
    fy = (py - grid_lo[1]) / cell
    in_grid = 0.0 <= fx < nx and 0.0 <= fy < ny
    if in_grid:
        g = int(fx) * ny + int(fy)
        first, last = offsets[g], offsets[g + 1]
    else:
        first, last = 0, n_columns
    filled = 0
    for i in range(first, last):
        c = indices[i] if in_grid else i
        dx = columns[c, 0] - px
        dy = columns[c, 1] - py
        s = np.sqrt(dx * dx + dy * dy) - columns[c, 2]
        if filled == m and s >= best_d[m - 1]:
            continue
        k = filled if filled < m else m - 1
        while k > 0 and best_d[k - 1] > s:
            best_d[k] = best_d[k - 1]
            best_c[k] = best_c[k - 1]
            k -= 1
        best_d[k] = s
        best_c[k] = c
        if filled < m:
            filled += 1
    return filled

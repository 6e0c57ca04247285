"""The random columns world (thesis Fig. 4.1a, section 5.1): vertical columns at seeded
random positions in a 20 x 20 m area, and the four tracks of Table 5.2.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np

from swarmkit.core.registry import WORLDS
from swarmkit.core.world import World, WorldBatch
from swarmkit.worlds.base import columns_mesh
from swarmkit.worlds.esdf import column_esdf
from swarmkit.worlds.layouts import as_range, check_ranges, draw_into, midpoint
from swarmkit.worlds.tracks import (
    COLUMN_TRACKS,
    check_column_world,
    column_tracks,
    parse_tracks,
    place_columns,
    select_track,
)

# Columns reach this far below the floor and above the ceiling, so inside the bounds
# the world is an extrusion and its ESDF does not depend on z.
OVERHANG = 1.0  # m


@WORLDS.register("random_columns")
class RandomColumns(World):
    """``n_columns`` vertical columns uniform in the area ``x in [0, area_x]``,
    ``y in [-area_y / 2, area_y / 2]``; the agents start just before it (x < 0)."""

    @dataclass
    class Params:
        track: str = "1"  # -, name of the flown track: "1".."4" (Table 5.2) or one of `tracks`
        seed: int = 0  # -, seed of the column positions (numpy default_rng)
        n_columns: int | tuple[int, int] = 100  # count, columns in the area (section 5.1)
        column_radius: float | tuple[float, float] = 0.2  # m, radius of every column
        area: tuple[float, float] = (20.0, 20.0)  # m, x and y size of the column area
        margin: float = 3.0  # m, free border between the column area and the bounds
        height: float = 4.0  # m, ceiling; the floor is z = 0
        flight_height: float = 1.5  # m, height of the starts and waypoints of the tracks
        waypoint_radius: float = 1.5  # m, tolerance alpha_wp of every waypoint (section 3.2)
        clearance: float = 1.0  # m, least gap between a column and any waypoint disk or start
        esdf_spacing: float = 0.1  # m, ESDF grid spacing
        tracks: dict[str, Any] = field(default_factory=dict)  # m, more tracks (parse_track)

        def __post_init__(self) -> None:
            check_ranges(self, "n_columns", "column_radius")
            check_column_world(self, COLUMN_TRACKS)

    def __init__(
        self, params: Params, *, agent_radius: float = 0.3, n_agents: int = 4, **context: Any
    ) -> None:
        p = self.params = params
        tracks = column_tracks(p.flight_height, p.waypoint_radius)
        tracks.update(parse_tracks(p.tracks, p.waypoint_radius))
        ax, ay = p.area
        lo = np.array([-p.margin, -0.5 * ay - p.margin, 0.0])
        hi = np.array([ax + p.margin, 0.5 * ay + p.margin, p.height])
        # Rejection sampling against the footprints of every track of this world, not
        # only the flown one, so the layout of a seed is the same for all tracks and no
        # seed can put a column in a waypoint or on a start (tracks.place_columns).
        # A range of counts or radii is drawn per layout with world.layouts=per_world; the
        # world's own layout takes their midpoints.
        columns = place_columns(
            np.random.default_rng(p.seed),
            round(midpoint(p.n_columns)),
            (0.0, -0.5 * ay),
            (ax, 0.5 * ay),
            midpoint(p.column_radius),
            (lo[2] - OVERHANG, hi[2] + OVERHANG),
            list(tracks.values()),
            p.clearance,
        )
        drawn = columns.copy()
        drawn[:, 3], drawn[:, 4] = lo[2], hi[2]
        super().__init__(
            name="random_columns",
            bounds_lo=lo,
            bounds_hi=hi,
            esdf=column_esdf(columns, lo, hi, p.esdf_spacing),
            tracks=tracks,
            track=select_track(tracks, p.track),
            columns=columns,
            mesh=columns_mesh(drawn),
        )
        self.validate_track(self.track, agent_radius, n_agents, "world.track")

    procedural = True
    layout_params = ("n_columns", "column_radius", "clearance")

    @property
    def max_columns(self) -> int:
        return int(as_range(self.params.n_columns)[1])

    def draw_layouts(self, batch: WorldBatch, worlds: np.ndarray, seeds: np.ndarray) -> None:
        p = self.params
        ax, ay = p.area
        lo, hi = self.bounds_lo, self.bounds_hi
        n_lo, n_hi = as_range(p.n_columns)
        draw_into(
            batch, worlds, seeds,
            n_columns=(int(n_lo), int(n_hi)), radius=as_range(p.column_radius),
            area_lo=(0.0, -0.5 * ay), area_hi=(ax, 0.5 * ay),
            z_range=(lo[2] - OVERHANG, hi[2] + OVERHANG), clearance=p.clearance,
            min_spacing=0.0, count_key="n_columns",
        )  # fmt: skip

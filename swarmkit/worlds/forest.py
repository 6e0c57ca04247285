"""The forest world (thesis section 5.2, Fig. 4.1b): a replica of the PACNav forest,
104 trunks in a 50 x 50 m area, and ten 40 m tracks with a waypoint every 5 m.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np

from swarmkit.core.errors import require
from swarmkit.core.registry import WORLDS
from swarmkit.core.world import World, WorldBatch
from swarmkit.worlds.base import columns_mesh
from swarmkit.worlds.esdf import column_esdf
from swarmkit.worlds.layouts import as_range, check_ranges, draw_into, midpoint
from swarmkit.worlds.tracks import (
    check_column_world,
    parse_tracks,
    place_columns,
    select_track,
    straight_track,
)

OVERHANG = 1.0  # m, trunks reach this far below the floor and above the ceiling
TRACK_LENGTH = 40.0  # m, start to goal (section 5.2)
N_WAYPOINTS = 8  # 7 intermediate waypoints and the goal: one every 5 m (section 5.2)

# Start centroid (x, y) in m and heading in degrees of the ten tracks; the area is
# centred on the origin, so every 40 m line stays inside the default 50 x 50 m forest.
FOREST_TRACKS: dict[str, tuple[float, float, float]] = {
    "1": (-20.0, -15.0, 0.0),
    "2": (-20.0, 0.0, 0.0),
    "3": (-20.0, 15.0, 0.0),
    "4": (-15.0, -20.0, 90.0),
    "5": (0.0, -20.0, 90.0),
    "6": (15.0, -20.0, 90.0),
    "7": (-14.142, -14.142, 45.0),
    "8": (14.142, -14.142, 135.0),
    "9": (20.0, 7.5, 180.0),
    "10": (7.5, 20.0, 270.0),
}


@WORLDS.register("forest")
class Forest(World):
    """``n_trees`` vertical trunks uniform in ``[-area_x / 2, area_x / 2] x [-area_y / 2,
    area_y / 2]`` with at least ``min_tree_spacing`` between trunks; tracks "1".."10"."""

    @dataclass
    class Params:
        track: str = "1"  # -, name of the flown track: "1".."10" or one of `tracks`
        seed: int = 0  # -, seed of the tree positions (numpy default_rng)
        n_trees: int | tuple[int, int] = 104  # count, trees in the forest (PACNav, section 5.2)
        trunk_radius: float | tuple[float, float] = 0.25  # m, radius of every trunk
        area: tuple[float, float] = (50.0, 50.0)  # m, x and y size of the forest, centred on 0
        margin: float = 3.0  # m, free border between the forest and the bounds
        height: float = 5.0  # m, ceiling; the floor is z = 0
        flight_height: float = 1.5  # m, height of the starts and waypoints of the tracks
        waypoint_radius: float = 1.5  # m, tolerance alpha_wp of every waypoint (section 3.2)
        clearance: float = 0.8  # m, least gap between a trunk and any waypoint disk or start
        min_tree_spacing: float = 2.0  # m, least distance between two trunk axes
        esdf_spacing: float = 0.1  # m, ESDF grid spacing
        tracks: dict[str, Any] = field(default_factory=dict)  # m, more tracks (parse_track)

        def __post_init__(self) -> None:
            check_ranges(self, "n_trees", "trunk_radius")
            require(
                self.min_tree_spacing >= 0,
                "min_tree_spacing",
                self.min_tree_spacing,
                "must be >= 0 m",
            )
            check_column_world(self, FOREST_TRACKS)

    def __init__(
        self, params: Params, *, agent_radius: float = 0.3, n_agents: int = 4, **context: Any
    ) -> None:
        p = self.params = params
        tracks = {
            name: straight_track(
                name,
                (x, y, p.flight_height),
                np.deg2rad(deg),
                TRACK_LENGTH,
                N_WAYPOINTS,
                p.waypoint_radius,
            )
            for name, (x, y, deg) in FOREST_TRACKS.items()
        }
        tracks.update(parse_tracks(p.tracks, p.waypoint_radius))
        ax, ay = p.area
        lo = np.array([-0.5 * ax - p.margin, -0.5 * ay - p.margin, 0.0])
        hi = np.array([0.5 * ax + p.margin, 0.5 * ay + p.margin, p.height])
        # One forest for all tracks, as in section 5.2 (ten experiments in one forest):
        # trees are rejection-sampled clear of the waypoints and starts of every track.
        # Ranges are drawn per layout with world.layouts=per_world; this layout takes
        # their midpoints.
        trees = place_columns(
            np.random.default_rng(p.seed),
            round(midpoint(p.n_trees)),
            (-0.5 * ax, -0.5 * ay),
            (0.5 * ax, 0.5 * ay),
            midpoint(p.trunk_radius),
            (lo[2] - OVERHANG, hi[2] + OVERHANG),
            list(tracks.values()),
            p.clearance,
            p.min_tree_spacing,
            field="n_trees",
        )
        drawn = trees.copy()
        drawn[:, 3], drawn[:, 4] = lo[2], hi[2]
        super().__init__(
            name="forest",
            bounds_lo=lo,
            bounds_hi=hi,
            esdf=column_esdf(trees, lo, hi, p.esdf_spacing),
            tracks=tracks,
            track=select_track(tracks, p.track),
            columns=trees,
            mesh=columns_mesh(drawn),
        )
        self.validate_track(self.track, agent_radius, n_agents, "world.track")

    procedural = True
    layout_params = ("n_trees", "trunk_radius", "clearance", "min_tree_spacing")

    @property
    def max_columns(self) -> int:
        return int(as_range(self.params.n_trees)[1])

    def draw_layouts(self, batch: WorldBatch, worlds: np.ndarray, seeds: np.ndarray) -> None:
        p = self.params
        ax, ay = p.area
        lo, hi = self.bounds_lo, self.bounds_hi
        n_lo, n_hi = as_range(p.n_trees)
        draw_into(
            batch, worlds, seeds,
            n_columns=(int(n_lo), int(n_hi)), radius=as_range(p.trunk_radius),
            area_lo=(-0.5 * ax, -0.5 * ay), area_hi=(0.5 * ax, 0.5 * ay),
            z_range=(lo[2] - OVERHANG, hi[2] + OVERHANG), clearance=p.clearance,
            min_spacing=p.min_tree_spacing, count_key="n_trees",
        )  # fmt: skip

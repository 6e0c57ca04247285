"""A world without obstacles: bounds and the random-columns tracks, for scripted flights
and dynamics checks.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np

from swarmkit.core.errors import require
from swarmkit.core.registry import WORLDS
from swarmkit.core.world import World
from swarmkit.worlds.esdf import FAR, constant_esdf
from swarmkit.worlds.tracks import (
    COLUMN_START,
    COLUMN_TRACKS,
    check_track_choice,
    column_tracks,
    make_track,
    parse_tracks,
    select_track,
)

LINE_LENGTH = 10.0  # m, from the start centroid to the one waypoint of track "line"


@WORLDS.register("empty")
class Empty(World):
    """Only bounds: the ESDF reads ``FAR`` (100 m) everywhere. Tracks "1".."4" are those
    of ``random_columns``; "line" is one waypoint 10 m ahead of the start."""

    @dataclass
    class Params:
        track: str = "line"  # -, name of the flown track: "line", "1".."4" or one of `tracks`
        seed: int = 0  # -, unused (nothing is random); every world takes a seed
        bounds_lo: tuple[float, float, float] = (-3.0, -13.0, 0.0)  # m, lower corner; z: floor
        bounds_hi: tuple[float, float, float] = (23.0, 13.0, 4.0)  # m, upper corner
        flight_height: float = 1.5  # m, height of the starts and waypoints of the tracks
        waypoint_radius: float = 1.5  # m, tolerance alpha_wp of every waypoint (section 3.2)
        tracks: dict[str, Any] = field(default_factory=dict)  # m, more tracks (parse_track)

        def __post_init__(self) -> None:
            lo, hi = np.array(self.bounds_lo), np.array(self.bounds_hi)
            require(
                bool(np.all(hi > lo)),
                "bounds_hi",
                self.bounds_hi,
                f"must exceed bounds_lo {list(self.bounds_lo)} on every axis (m)",
            )
            require(
                lo[2] < self.flight_height < hi[2],
                "flight_height",
                self.flight_height,
                f"must be between the floor ({lo[2]} m) and the ceiling ({hi[2]} m)",
            )
            require(
                self.waypoint_radius > 0, "waypoint_radius", self.waypoint_radius, "must be > 0 m"
            )
            check_track_choice(
                self.track, ["line", *COLUMN_TRACKS], self.tracks, self.waypoint_radius
            )

    def __init__(
        self, params: Params, *, agent_radius: float = 0.3, n_agents: int = 4, **context: Any
    ) -> None:
        p = self.params = params
        h = p.flight_height
        start = (*COLUMN_START, h)
        tracks = {
            "line": make_track(
                "line",
                start,
                [(COLUMN_START[0] + LINE_LENGTH, COLUMN_START[1], h)],
                p.waypoint_radius,
                formation_heading=0.0,
            )
        }
        tracks.update(column_tracks(h, p.waypoint_radius))
        tracks.update(parse_tracks(p.tracks, p.waypoint_radius))
        lo = np.array(p.bounds_lo, dtype=np.float64)
        hi = np.array(p.bounds_hi, dtype=np.float64)
        super().__init__(
            name="empty",
            bounds_lo=lo,
            bounds_hi=hi,
            esdf=constant_esdf(lo, hi, FAR),
            tracks=tracks,
            track=select_track(tracks, p.track),
            columns=np.zeros((0, 5)),
        )
        self.validate_track(self.track, agent_radius, n_agents, "world.track")

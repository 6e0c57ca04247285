"""A world made of any closed triangle mesh file, with tracks given in the config.

The ESDF is built once per mesh and grid (exact near the surface, see
:mod:`swarmkit.worlds.esdf`) and cached on disk, so later runs load it in a blink.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, Literal

import numpy as np

from swarmkit.core.errors import ParamError, require
from swarmkit.core.registry import WORLDS
from swarmkit.core.world import World
from swarmkit.worlds.esdf import (
    DEFAULT_BAND,
    MESH_EXTENSIONS,
    grid_shape,
    load_mesh,
    mesh_esdf,
    prepare_mesh,
)
from swarmkit.worlds.tracks import RANDOM, check_track_choice, parse_tracks, select_track

MAX_NODES = 200_000_000  # ESDF grid nodes (800 MB of float32) beyond which we refuse


@WORLDS.register("mesh")
class MeshWorld(World):
    """Obstacles from a mesh file; bounds from its bounding box grown by ``padding``
    (or given), the floor at ``floor_z`` (default: the bottom of the mesh)."""

    @dataclass
    class Params:
        path: str = ""  # -, mesh file (.obj .stl .ply .glb .gltf .off); required
        tracks: dict[str, Any] = field(default_factory=dict)  # m, tracks by name; required
        track: str = ""  # -, name of the flown track in `tracks`; "" flies the first one
        seed: int = 0  # -, unused (nothing is random); every world takes a seed
        scale: float = 1.0  # -, factor on the file's coordinates (0.001 for a file in mm)
        up_axis: Literal["z", "y"] = "z"  # -, the file's up axis; "y" for glTF-style files
        padding: float = 1.0  # m, free space around the mesh's bounding box in the bounds
        bounds_lo: tuple[float, float, float] | None = None  # m, lower corner; null: padded box
        bounds_hi: tuple[float, float, float] | None = None  # m, upper corner; null: padded box
        floor_z: float | None = None  # m, height of the floor; null: the bottom of the mesh
        esdf_spacing: float = 0.1  # m, ESDF grid spacing
        exact_band: int = DEFAULT_BAND  # cells, width of the exact-distance band each side
        waypoint_radius: float = 1.5  # m, tolerance alpha_wp of waypoints that give none

        def __post_init__(self) -> None:
            require(
                bool(self.path),
                "path",
                self.path,
                "a mesh file, one of " + " ".join(MESH_EXTENSIONS),
            )
            require(self.scale > 0, "scale", self.scale, "must be > 0")
            require(self.padding >= 0, "padding", self.padding, "must be >= 0 m")
            require(
                0 < self.esdf_spacing <= 10.0,
                "esdf_spacing",
                self.esdf_spacing,
                "must be in (0, 10] m",
            )
            require(self.exact_band >= 1, "exact_band", self.exact_band, "must be >= 1 cell")
            require(
                self.waypoint_radius > 0, "waypoint_radius", self.waypoint_radius, "must be > 0 m"
            )
            require(
                len(self.tracks) > 0 or self.track == RANDOM,
                "tracks",
                self.tracks,
                "at least one track {name: {waypoints: [{position: [x, y, z]}], "
                "starts: [[x, y, z], ...]}}, or track: random",
            )
            if self.track:
                check_track_choice(self.track, [], self.tracks, self.waypoint_radius)
            else:
                parse_tracks(self.tracks, self.waypoint_radius)

    def __init__(
        self, params: Params, *, agent_radius: float = 0.3, n_agents: int = 4, **context: Any
    ) -> None:
        p = self.params = params
        raw = load_mesh(p.path, where="world.path")
        if p.up_axis == "y":
            # y-up files (glTF convention) to z-up: (x, y, z) -> (x, -z, y)
            raw.vertices = raw.vertices[:, [0, 2, 1]] * np.array([1.0, -1.0, 1.0])
        if p.scale != 1.0:
            raw.vertices = raw.vertices * p.scale
        mesh = prepare_mesh(raw, p.path, where="world.path")
        lo = mesh.bounds[0] - p.padding
        hi = mesh.bounds[1] + p.padding
        lo[2] = mesh.bounds[0][2] if p.floor_z is None else p.floor_z
        if p.bounds_lo is not None:
            lo = np.array(p.bounds_lo, dtype=np.float64)
        if p.bounds_hi is not None:
            hi = np.array(p.bounds_hi, dtype=np.float64)
        if p.bounds_lo is not None and p.floor_z is not None:
            lo[2] = p.floor_z
        if not np.all(hi > lo):
            raise ParamError(
                "bounds_hi", hi.tolist(), f"must exceed bounds_lo {lo.tolist()} on every axis (m)"
            )
        nodes = int(np.prod(grid_shape(lo, hi, p.esdf_spacing)))
        if nodes > MAX_NODES:
            raise ParamError(
                "esdf_spacing",
                p.esdf_spacing,
                f"gives {nodes} ESDF nodes over bounds {lo.tolist()}..{hi.tolist()}"
                f"; at most {MAX_NODES}: use a coarser spacing or smaller bounds",
            )
        tracks = parse_tracks(p.tracks, p.waypoint_radius)
        super().__init__(
            name="mesh",
            bounds_lo=lo,
            bounds_hi=hi,
            esdf=mesh_esdf(mesh, lo, hi, p.esdf_spacing, band=p.exact_band),
            tracks=tracks,
            track=select_track(tracks, p.track or next(iter(tracks), "")),
            mesh=mesh,
        )
        self.validate_track(self.track, agent_radius, n_agents, "world.track")

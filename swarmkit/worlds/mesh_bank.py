"""A bank of mesh worlds: several mesh files, one of which each parallel world flies.

Every mesh's ESDF is built once on one grid that covers them all, and cached on disk like
a single mesh's. At each fresh layout a world draws a map of the bank from its layout
seed (``seed % n_maps``), and flies the map's own named track or a random track drawn
around its obstacles (``world.track=random``).
"""

from __future__ import annotations

import glob
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Literal

import numpy as np

from swarmkit.core.errors import ConfigError, ParamError, require
from swarmkit.core.registry import WORLDS
from swarmkit.core.world import Esdf, World, WorldBatch
from swarmkit.worlds.esdf import (
    DEFAULT_BAND,
    MESH_EXTENSIONS,
    grid_shape,
    load_mesh,
    mesh_esdf,
    prepare_mesh,
)
from swarmkit.worlds.tracks import RANDOM, parse_track, select_track

MAX_BYTES = 2_000_000_000  # default cap on the bank's ESDF grids together, bytes


@WORLDS.register("mesh_bank")
class MeshBank(World):
    """Obstacles from several mesh files; bounds: the padded box around all of them."""

    @dataclass
    class Params:
        paths: list[str] = field(default_factory=list)  # -, mesh files or globs; required
        # m, a track for every map: {<file stem>: {waypoints: [...], starts: [...]}}; with
        # track: random, none are needed
        tracks: dict[str, Any] = field(default_factory=dict)
        track: str = RANDOM  # -, "random", or "own": every map flies its track in `tracks`
        seed: int = 0  # -, unused (maps are drawn from the layout seeds)
        scale: float = 1.0  # -, factor on the files' coordinates
        up_axis: Literal["z", "y"] = "z"  # -, the files' up axis
        padding: float = 1.0  # m, free space around the meshes' bounding box
        floor_z: float | None = None  # m, height of the floor; null: the lowest mesh bottom
        esdf_spacing: float = 0.1  # m, ESDF grid spacing
        exact_band: int = DEFAULT_BAND  # cells, width of the exact-distance band
        waypoint_radius: float = 1.5  # m, tolerance of waypoints that give none
        max_bytes: int = MAX_BYTES  # bytes, the most the bank's ESDF grids may take together

        def __post_init__(self) -> None:
            require(
                len(self.paths) > 0,
                "paths",
                self.paths,
                "a list of mesh files or globs (" + " ".join(MESH_EXTENSIONS) + ")",
            )
            require(self.track in (RANDOM, "own"), "track", self.track, "'random' or 'own'")
            require(self.scale > 0, "scale", self.scale, "must be > 0")
            require(self.padding >= 0, "padding", self.padding, "must be >= 0 m")
            require(0 < self.esdf_spacing <= 10.0, "esdf_spacing", self.esdf_spacing,
                    "must be in (0, 10] m")  # fmt: skip
            require(self.exact_band >= 1, "exact_band", self.exact_band, "must be >= 1 cell")
            require(self.max_bytes > 0, "max_bytes", self.max_bytes, "must be > 0 bytes")

    procedural = True

    def __init__(
        self, params: Params, *, agent_radius: float = 0.3, n_agents: int = 4, **context: Any
    ) -> None:
        p = self.params = params
        files = _expand(p.paths)
        meshes = []
        for f in files:
            raw = load_mesh(f, where="world.paths")
            if p.up_axis == "y":
                raw.vertices = raw.vertices[:, [0, 2, 1]] * np.array([1.0, -1.0, 1.0])
            if p.scale != 1.0:
                raw.vertices = raw.vertices * p.scale
            meshes.append(prepare_mesh(raw, f, where="world.paths"))
        lo = np.min([m.bounds[0] for m in meshes], axis=0) - p.padding
        hi = np.max([m.bounds[1] for m in meshes], axis=0) + p.padding
        lo[2] = min(m.bounds[0][2] for m in meshes) if p.floor_z is None else p.floor_z
        if not np.all(hi > lo):
            raise ParamError("floor_z", p.floor_z, f"must lie below the meshes' top {hi[2]} m")
        shape = grid_shape(lo, hi, p.esdf_spacing)
        size = len(meshes) * int(np.prod(shape)) * 4
        if size > p.max_bytes:
            raise ConfigError(
                f"world.paths: {len(meshes)} meshes on a {shape[0]} x {shape[1]} x {shape[2]} "
                f"grid take {size / 1e9:.2f} GB of ESDF, over world.max_bytes="
                f"{p.max_bytes / 1e9:.2f} GB; use fewer files, a coarser world.esdf_spacing "
                f"or raise world.max_bytes"
            )
        esdfs = [mesh_esdf(m, lo, hi, p.esdf_spacing, band=p.exact_band) for m in meshes]
        self.files = files
        self.meshes = meshes
        self.grids = np.ascontiguousarray(np.stack([e.values for e in esdfs]))
        self.map_tracks = []
        if p.track == "own":
            for f in files:
                stem = Path(f).stem
                if stem not in p.tracks:
                    raise ConfigError(
                        f"world.tracks: no track for map {stem!r} ({f}); with world.track=own "
                        f"give every file's stem a track, or use world.track=random"
                    )
                self.map_tracks.append(parse_track(stem, p.tracks[stem], p.waypoint_radius))
        super().__init__(
            name="mesh_bank",
            bounds_lo=lo,
            bounds_hi=hi,
            esdf=esdfs[0],
            tracks={},
            track=select_track({}, RANDOM) if p.track == RANDOM else self.map_tracks[0],
            mesh=meshes[0],
        )
        for k, track in enumerate(self.map_tracks):
            self.esdf = esdfs[k]
            try:
                self.validate_track(track, agent_radius, n_agents, f"world.tracks.{track.name}")
            finally:
                self.esdf = esdfs[0]
        self.extras["files"] = [str(f) for f in files]

    @property
    def n_maps(self) -> int:
        return len(self.meshes)

    def bank(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """The grids (M, nx, ny, nz) and bounds (M, 3) x 2 of every map."""
        m = self.n_maps
        return (
            self.grids,
            np.repeat(self.bounds_lo[None], m, axis=0),
            np.repeat(self.bounds_hi[None], m, axis=0),
        )

    def draw_layouts(self, batch: WorldBatch, worlds: np.ndarray, seeds: np.ndarray) -> None:
        """Each world takes map ``seed % n_maps`` and, with track=own, that map's track."""
        maps = np.asarray(seeds, dtype=np.int64) % self.n_maps
        batch.layout[worlds] = maps
        if not self.map_tracks:
            return
        A = batch.starts.shape[1]
        for m in np.unique(maps):
            rows = worlds[maps == m]
            t = self.map_tracks[m]
            k = len(t.waypoints)
            batch.wp_position[rows] = t.positions[-1]
            batch.wp_normal[rows] = t.normals[-1]
            batch.wp_position[rows, :k] = t.positions
            batch.wp_normal[rows, :k] = t.normals
            batch.wp_radius[rows] = t.radii[-1]
            batch.wp_radius[rows, :k] = t.radii
            batch.n_waypoints[rows] = k
            batch.starts[rows] = t.starts[:A]
            batch.start_centre[rows] = t.start_centre
            batch.start_yaw[rows] = t.start_yaw

    @property
    def max_waypoints(self) -> int:
        return max((len(t.waypoints) for t in self.map_tracks), default=0)

    def map_esdf(self, m: int) -> Esdf:
        return Esdf(self.esdf.origin, self.esdf.spacing, self.grids[m])


def _expand(paths: list[str]) -> list[str]:
    """Files and glob matches in the order given, each once; a pattern with no match or a
    missing file is refused."""
    out: list[str] = []
    for pattern in paths:
        found = sorted(glob.glob(str(Path(pattern).expanduser())))
        if not found:
            raise ConfigError(f"world.paths: {pattern!r} matches no file")
        out += [f for f in found if f not in out]
    return out

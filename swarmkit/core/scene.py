"""The scene: every parallel world's layout and track, and the draws that renew them.

The simulation owns one :class:`Scene`. With ``world.layouts=shared`` (the thesis's setup)
all worlds fly the world plugin's one layout; with ``per_world`` each world draws a
layout of its own from a seed, at its first episode and then every
``world.regenerate_every`` episodes. ``world.track=random`` draws a start formation and
waypoints per world and episode. Seeds come from the simulation's generator (the
training stream, below :data:`~swarmkit.core.procedural.HELD_OUT_START`) or, with
``world.layout_seed=S``, are S, S+1, ... in the order of the draws since the last full
reset (world w of a reset draws S + w).
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable, Mapping
from typing import Any

import numpy as np

from swarmkit.core.errors import ConfigError
from swarmkit.core.procedural import (
    GENERIC_WORLD_KEYS,
    HELD_OUT_START,
    LayoutParams,
    RandomTrackParams,
)
from swarmkit.core.procedural import draw_tracks as track_kernel
from swarmkit.core.registry import make_params
from swarmkit.core.world import World, WorldBatch, packed_columns, sort_layouts

_NO_GRIDS = np.zeros((0, 2, 2, 2), dtype=np.float32)
# The WorldBatch arrays that make up the worlds' tracks.
TRACK_ARRAYS = (
    "wp_position",
    "wp_normal",
    "wp_radius",
    "n_waypoints",
    "starts",
    "start_centre",
    "start_yaw",
    "track_seed",
)


def split_world_options(
    wparams: Mapping[str, Any],
) -> tuple[dict[str, Any], LayoutParams, RandomTrackParams]:
    """The world plugin's own parameters, and the layout and random-track options."""
    own = {k: v for k, v in wparams.items() if k not in GENERIC_WORLD_KEYS}
    layout = make_params(
        LayoutParams,
        {k: wparams[k] for k in ("layouts", "regenerate_every", "layout_seed") if k in wparams},
        "world",
    )
    random_track = make_params(
        RandomTrackParams, wparams.get("random_track") or {}, "world.random_track"
    )
    return own, layout, random_track


def formation_offsets(n_agents: int, spacing: float) -> np.ndarray:
    """Start offsets (n, 2) [forward, left] of the formation the named tracks use, m.

    Rows of four across the heading, the slots from the centre out, front row first, so
    four agents form a 2 x 2 block (as :func:`swarmkit.worlds.tracks.formation`).
    """
    per_row = 4
    n = max(n_agents, 8)
    rows = int(np.ceil(n / per_row))
    lateral = (np.arange(per_row) - 0.5 * (per_row - 1)) * spacing
    depth = (0.5 * (rows - 1) - np.arange(rows)) * spacing
    slots = [(d, lat) for d in depth for lat in lateral]
    slots.sort(key=lambda s: (round(abs(s[1]), 6), round(abs(s[0]), 6), -s[0], -s[1]))
    return np.ascontiguousarray(np.array(slots[:n_agents], dtype=np.float64).reshape(-1, 2))


class Scene:
    """The layouts and tracks of ``n_worlds`` worlds of ``n_agents`` agents each."""

    def __init__(
        self,
        world: World,
        layout: LayoutParams,
        random_track: RandomTrackParams,
        n_worlds: int,
        n_agents: int,
        rng: np.random.Generator,
    ) -> None:
        self.world = world
        self.options = layout
        self.random_track = random_track
        self.n_worlds, self.n_agents = n_worlds, n_agents
        # A bank of maps (a world with ``bank()``) always gives each world one of its maps.
        self.is_bank = hasattr(world, "bank")
        self.per_world = layout.layouts == "per_world" or self.is_bank
        self.random = world.track is None
        if self.per_world and not world.procedural:
            world.draw_layouts(None, np.zeros(0, dtype=np.int64), np.zeros(0))  # raises
        W, A = n_worlds, n_agents
        rt = random_track
        if self.random:
            K = rt.n_waypoints[1]
        else:
            K = max(len(world.track.waypoints), getattr(world, "max_waypoints", 0))
        if self.is_bank:
            grids, lo, hi = world.bank()
            L = len(grids)
            layout_of = np.zeros(W, dtype=np.int64)
            columns = np.zeros((L, 0, 5))
            n_columns = np.zeros(L, dtype=np.int64)
        elif self.per_world:
            L, C = W, world.max_columns
            layout_of = np.arange(W, dtype=np.int64)
            columns = np.zeros((L, C, 5))
            columns[:, :, 0:2] = 1e9  # unused rows: radius 0, far away
            n_columns = np.zeros(L, dtype=np.int64)
            grids = _NO_GRIDS
            lo = np.repeat(world.bounds_lo[None], L, axis=0)
            hi = np.repeat(world.bounds_hi[None], L, axis=0)
        else:
            own = world.columns if world.columns is not None else np.zeros((0, 5))
            layout_of = np.zeros(W, dtype=np.int64)
            columns = np.ascontiguousarray(own, dtype=np.float64)[None]
            n_columns = np.array([len(own)], dtype=np.int64)
            grids = world.esdf.values[None]
            lo, hi = world.bounds_lo[None].copy(), world.bounds_hi[None].copy()
        origin = world.esdf.origin
        spacing = world.esdf.spacing
        packed, zspan = packed_columns(columns)
        self.batch = WorldBatch(
            layout=layout_of,
            columns=columns,
            n_columns=n_columns,
            max_radius=columns[:, :, 2].max(axis=1, initial=0.0),
            packed=packed,
            zspan=zspan,
            grids=grids,
            grid_origin=np.ascontiguousarray(origin, dtype=np.float64),
            grid_spacing=float(spacing),
            bounds_lo=np.ascontiguousarray(lo, dtype=np.float64),
            bounds_hi=np.ascontiguousarray(hi, dtype=np.float64),
            wp_position=np.zeros((W, K, 3)),
            wp_normal=np.zeros((W, K, 3)),
            wp_radius=np.ones((W, K)),
            n_waypoints=np.full(W, K, dtype=np.int64),
            starts=np.zeros((W, A, 3)),
            start_centre=np.zeros((W, 3)),
            start_yaw=np.zeros(W),
            layout_seed=np.full(W, -1, dtype=np.int64),
            track_seed=np.full(W, -1, dtype=np.int64),
            per_world=self.per_world,
        )
        if not self.random:
            t = world.track
            self.batch.wp_position[:] = t.positions
            self.batch.wp_normal[:] = t.normals
            self.batch.wp_radius[:] = t.radii
            self.batch.starts[:] = t.starts[:A]
            self.batch.start_centre[:] = t.start_centre
            self.batch.start_yaw[:] = t.start_yaw
        self.formation = formation_offsets(A, rt.spacing)
        self.episodes_left = np.zeros(W, dtype=np.int64)  # episodes before a fresh layout
        self.draws = 0  # seeds handed out since the last reseed (layout_seed=S)
        self.rng = rng

    @property
    def max_waypoints(self) -> int:
        return int(self.batch.wp_position.shape[1])

    def reseed(self, rng: np.random.Generator) -> None:
        """Start the seed streams again (the simulation was reseeded)."""
        self.rng = rng
        self.restart()

    def restart(self) -> None:
        """Every world starts anew (a full reset): each draws a fresh layout, and the
        consecutive seeds of ``world.layout_seed=S`` begin at S again, so that the
        episodes after a reset are those the env was built with."""
        self.draws = 0
        self.episodes_left[:] = 0

    def _seeds(self, n: int) -> np.ndarray:
        if self.options.layout_seed is None:
            return self.rng.integers(0, HELD_OUT_START, size=n, dtype=np.int64)
        start = self.options.layout_seed + self.draws
        self.draws += n
        if start < HELD_OUT_START <= start + n - 1:
            raise ConfigError(
                f"world.layout_seed={self.options.layout_seed}: the consecutive seeds reached "
                f"{HELD_OUT_START}, where the held-out seeds start; begin lower or use "
                f"world.layout_seed=null"
            )
        return np.arange(start, start + n, dtype=np.int64)

    def new_episodes(self, worlds: np.ndarray) -> None:
        """Give ``worlds``, about to start an episode, their layouts and tracks."""
        if not (self.per_world or self.random) or len(worlds) == 0:
            return
        fresh = worlds
        if self.per_world:
            fresh = worlds[self.episodes_left[worlds] <= 0]
            self.episodes_left[fresh] = self.options.regenerate_every
            self.episodes_left[worlds] -= 1
        # A world with a fresh layout takes one seed for both its track and its layout;
        # a world that keeps its layout (or the shared one) draws its track around it.
        if self.per_world and len(fresh):
            seeds = self._seeds(len(fresh))
            if self.is_bank:
                # The map first, then a random track around its obstacles.
                self.batch.layout_seed[fresh] = seeds
                self.world.draw_layouts(self.batch, fresh, seeds)
                if self.random:
                    self.draw_tracks(fresh, seeds, around_obstacles=True)
            else:
                # A random track first, then columns kept clear of it.
                if self.random:
                    self.draw_tracks(fresh, seeds, around_obstacles=False)
                self.draw_layouts(fresh, seeds)
        if self.random:
            kept = np.setdiff1d(worlds, fresh) if self.per_world else worlds
            if len(kept):
                self.draw_tracks(kept, self._seeds(len(kept)), around_obstacles=True)

    def restore(
        self, worlds: np.ndarray, layout_seed: np.ndarray, track: Mapping[str, np.ndarray]
    ) -> None:
        """Put ``worlds`` back in the layouts of ``layout_seed`` with the given tracks
        (checkpoint resets: a saved swarm state is restored in its own layout)."""
        b = self.batch
        for key in TRACK_ARRAYS:
            getattr(b, key)[worlds] = track[key]
        if self.per_world:
            if self.is_bank:
                b.layout_seed[worlds] = layout_seed
                self.world.draw_layouts(b, worlds, layout_seed)
            else:
                self.draw_layouts(worlds, layout_seed)
            for key in TRACK_ARRAYS:  # a bank's own track must not replace the saved one
                getattr(b, key)[worlds] = track[key]

    def draw_layouts(self, worlds: np.ndarray, seeds: np.ndarray) -> None:
        """Layouts of their own for ``worlds`` from ``seeds``, kept clear of their tracks.

        The world plugin draws them; they are then sorted by x, with each one's largest
        radius noted, and packed: exact obstacle distances walk the columns outward in x
        (:func:`~swarmkit.core.world.sorted_column_distance`), and they and the LiDAR's
        column tracer read the packed copy (``WorldBatch.packed``).
        """
        b = self.batch
        b.layout_seed[worlds] = seeds
        self.world.draw_layouts(b, worlds, seeds)
        sort_layouts(b.columns, b.layout[worlds], b.max_radius, b.packed, b.zspan)

    def track_arrays(self, worlds: np.ndarray) -> dict[str, np.ndarray]:
        """Copies of the tracks of ``worlds``, for :meth:`restore`."""
        b = self.batch
        return {k: getattr(b, k)[worlds].copy() for k in TRACK_ARRAYS}

    def snapshot(self, worlds: np.ndarray) -> dict[str, np.ndarray]:
        """What ``worlds`` fly now, kept for the record of the episodes they start.

        Their tracks (:data:`TRACK_ARRAYS`), ``layout_seed`` and the columns of their
        layouts: ``columns`` (n, C, 5) with ``n_columns`` (n,) in use (the rows after
        are parked far away with radius 0), one row per world with per-world layouts and
        a single row, the shared layout, otherwise. A world's next reset may draw anew;
        the snapshot keeps what its episode flew.
        """
        worlds = np.asarray(worlds, dtype=np.int64)
        b = self.batch
        snap = self.track_arrays(worlds)
        snap["layout_seed"] = b.layout_seed[worlds].copy()
        rows = b.layout[worlds] if self.per_world else np.zeros(1, dtype=np.int64)
        snap["columns"] = b.columns[rows].copy()
        snap["n_columns"] = b.n_columns[rows].copy()
        return snap

    # -- generator parameters that move during training (train.curriculum) --------------
    def check_param(self, param: str, value: Any, where: str) -> Any:
        """The world plugin's params, or the random-track params (``random_track.<field>``),
        with ``param`` set to ``value``; the scene is left as it is.

        A world's ``param`` must be one it draws layouts with (``World.layout_params``),
        with per-world layouts; a random-track one needs ``world.track=random``. Refused
        with a ConfigError that starts with ``where``: an unknown field, a value the params
        refuse, more columns or waypoints than the arrays were sized for by the configured
        bounds, and a value with which a trial draw of eight layouts and tracks fails.
        """
        world, rt = self.world, self.random_track
        if param.startswith("random_track."):
            name = param.split(".", 1)[1]
            fields = [f.name for f in dataclasses.fields(rt)]
            if name not in fields:
                raise ConfigError(
                    f"{where}: random_track has no field {name!r}; allowed: "
                    + ", ".join(f"random_track.{f}" for f in fields)
                )
            if not self.random:
                raise ConfigError(
                    f"{where}: {param} moves random tracks; it needs world.track=random"
                )
            new = _replace(rt, name, value, f"{where}: world.random_track")
            if new.n_waypoints[1] > self.max_waypoints:
                raise ConfigError(
                    f"{where}: random_track.n_waypoints={list(new.n_waypoints)} holds up to "
                    f"{new.n_waypoints[1]} waypoints; the arrays hold "
                    f"{self.max_waypoints}, the configured world.random_track.n_waypoints "
                    f"upper bound: raise it"
                )
            self._trial(None, new, where)
            return new
        movable = world.layout_params
        if param not in movable:
            known = (
                [f.name for f in dataclasses.fields(world.params)]
                if dataclasses.is_dataclass(getattr(world, "params", None))
                else []
            )
            what = "is not a parameter of" if param not in known else "is not drawn per layout by"
            raise ConfigError(
                f"{where}: {param!r} {what} world {world.name!r}; allowed: "
                + ", ".join([*movable, "random_track.<field>"])
            )
        if not self.per_world:
            raise ConfigError(
                f"{where}: {param} moves the drawn layouts; it needs world.layouts=per_world"
            )
        new = _replace(world.params, param, value, f"{where}: world")
        held = self.batch.columns.shape[1]
        most = _with_params(world, new, lambda: world.max_columns)
        if most > held:
            configured = getattr(world.params, param)
            raise ConfigError(
                f"{where}: {param}={_plain(value)} draws up to {most} columns; the arrays hold "
                f"{held}, the upper bound of the configured world.{param}={_plain(configured)}: "
                f"raise it"
            )
        self._trial(new, rt, where)
        return new

    def set_param(self, param: str, value: Any, where: str) -> None:
        """Draw the layouts or tracks from now on with ``param`` at ``value`` (checked as
        :meth:`check_param`); those being flown stay until their worlds draw anew."""
        new = self.check_param(param, value, where)
        if param.startswith("random_track."):
            self.random_track = new
            self.formation = formation_offsets(self.n_agents, new.spacing)
        else:
            self.world.params = new

    def _trial(self, params: Any, random_track: RandomTrackParams, where: str) -> None:
        """Draw eight layouts and tracks in a scratch scene with these world ``params``
        (None: the world's own) and random-track parameters."""
        world = self.world
        trial = LayoutParams(layouts=self.options.layouts)

        def draw() -> None:
            scene = Scene(world, trial, random_track, 8, self.n_agents, np.random.default_rng(0))
            scene.new_episodes(np.arange(8))

        try:
            draw() if params is None else _with_params(world, params, draw)
        except ConfigError as exc:
            raise ConfigError(f"{where}: {exc}") from exc

    def draw_tracks(self, worlds: np.ndarray, seeds: np.ndarray, around_obstacles: bool) -> None:
        """Random tracks for ``worlds`` from ``seeds``: clear of their layouts' columns
        (``around_obstacles``) or before their columns are drawn around them."""
        b, rt = self.batch, self.random_track
        columns = b.columns if around_obstacles else b.columns[:, :0]
        grids = b.grids if around_obstacles else _NO_GRIDS.reshape(0, 1, 1, 1)
        if grids.shape[0] == 0:
            grids = np.zeros((0, 1, 1, 1), dtype=np.float32)
        failed = track_kernel(
            seeds, worlds, b.layout, self.formation,
            np.array(rt.n_waypoints, dtype=np.int64), np.array(rt.segment_length),
            np.deg2rad(rt.max_turn), rt.waypoint_radius, np.array(rt.height), rt.clearance,
            rt.bounds_clearance, b.bounds_lo, b.bounds_hi, np.ascontiguousarray(columns),
            grids, b.grid_origin, b.grid_spacing, rt.max_tries, b.wp_position, b.wp_normal,
            b.wp_radius, b.n_waypoints, b.starts, b.start_centre, b.start_yaw,
        )  # fmt: skip
        if failed >= 0:
            raise ConfigError(
                f"world.random_track: no track fitted in {rt.max_tries} draws (seed "
                f"{int(seeds[failed])}, world {self.world.name!r}); relax "
                f"world.random_track.segment_length (now {list(rt.segment_length)} m), "
                f"clearance ({rt.clearance} m), bounds_clearance ({rt.bounds_clearance} m) "
                f"or n_waypoints ({list(rt.n_waypoints)}), or raise max_tries"
            )
        b.track_seed[worlds] = seeds


def _plain(value: Any) -> Any:
    """A parameter value as the config writes it ([low, high] for a range)."""
    return list(value) if isinstance(value, tuple) else value


def _replace(params: Any, name: str, value: Any, where: str) -> Any:
    """``params`` (a dataclass) with ``name`` set to ``value``, coerced and checked as the
    config's own values are."""
    values = {f.name: getattr(params, f.name) for f in dataclasses.fields(params) if f.init}
    values[name] = value
    return make_params(type(params), values, where)


def _with_params(world: World, params: Any, fn: Callable[[], Any]) -> Any:
    """``fn()`` with ``world.params`` set to ``params`` meanwhile."""
    saved = world.params
    world.params = params
    try:
        return fn()
    finally:
        world.params = saved

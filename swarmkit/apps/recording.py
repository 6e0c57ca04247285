"""Flight recordings in Rerun (``.rrd``): the world, every agent's pose, trail, velocity
and LiDAR scan, the reward terms and swarm metrics as time series, and episode events.

``swarmkit record run=<run dir> | controller=<name>`` writes one, ``swarmkit view`` opens
it, and ``RecordingCallback`` writes one every N policy updates while training.
"""

from __future__ import annotations

import shlex
import subprocess
import sys
import uuid
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
from stable_baselines3.common.callbacks import BaseCallback

from swarmkit.apps.metrics import order, pairwise_distances
from swarmkit.core.env import SwarmVecEnv
from swarmkit.core.episode import AGENT, BOUNDS, END_REASONS, OBSTACLE, SUCCESS, TIMEOUT
from swarmkit.core.errors import ConfigError
from swarmkit.core.files import atomic_path

if TYPE_CHECKING:
    import rerun as rr

# Parallel worlds flown by `swarmkit record`: more episodes run in rounds of this many,
# which bounds the step buffers (about 2.5 MB per world of 1500 steps, 4 agents, LiDAR).
MAX_RECORD_WORLDS = 16

# Timelines of every recording: the simulated time and the step index, both running on
# across the episodes of a file (episode e + 1 starts one step after episode e ends).
TIME = "sim_time"
STEP = "step"

_AGENT_COLOURS = np.array(
    [
        [31, 119, 180],
        [255, 127, 14],
        [44, 160, 44],
        [214, 39, 40],
        [148, 103, 189],
        [140, 86, 75],
        [227, 119, 194],
        [127, 127, 127],
        [188, 189, 34],
        [23, 190, 207],
    ],
    dtype=np.uint8,
)
_WAYPOINT_OPEN = (200, 200, 200)  # no agent through yet
_WAYPOINT_SOME = (255, 170, 0)  # some agents through
_WAYPOINT_ALL = (40, 200, 80)  # every agent through
_COLLISION = (230, 30, 30, 110)


def agent_colour(i: int) -> np.ndarray:
    """RGB colour of agent ``i``, the same in the 3D view and the time series."""
    return _AGENT_COLOURS[i % len(_AGENT_COLOURS)]


# -- flying --------------------------------------------------------------------------


@dataclass
class Flight:
    """One episode of one world, every step from its start (t = 0) to its end (t = T)."""

    position: np.ndarray  # (T + 1, A, 3) float32, m, world frame
    quaternion: np.ndarray  # (T + 1, A, 4) float32, w x y z, body -> world
    velocity: np.ndarray  # (T + 1, A, 3) float32, m/s, world frame
    terms: dict[str, np.ndarray]  # reward term -> (T, A) float32 weighted value of steps 1..T
    reward: np.ndarray  # (T, A) float32, total reward of steps 1..T
    passed: np.ndarray  # (T, A) bool, the agent passed a waypoint in step t + 1
    collided: np.ndarray  # (T, A) int8, 0 or the collision's end reason code
    reason: int  # end reason code of the episode (END_REASONS)
    scan: np.ndarray | None  # (T + 1, A, n_rays) float32 LiDAR ranges, m; None without LiDAR
    sectors: np.ndarray | None  # (T + 1, A, m, 3) float32 sector minima relative to the agent, m
    # The world's track and layout as the episode began (Scene.snapshot of this world):
    # wp_position (K, 3), wp_normal (K, 3), wp_radius (K,), n_waypoints, starts (A, 3),
    # start_centre, start_yaw, track_seed, layout_seed, columns (n_columns, 5) in use.
    scene: dict[str, Any]

    @property
    def length(self) -> int:
        """Steps of the episode, T."""
        return len(self.reward)


def _has_scan(env: SwarmVecEnv) -> bool:
    return hasattr(env.sensor, "scan") and hasattr(env.sensor, "sector_points")


def fly(
    env: SwarmVecEnv,
    act: Callable[[np.ndarray], np.ndarray],
    episodes: int = 1,
    seed: int | None = None,
) -> list[Flight]:
    """Fly ``episodes`` episodes with ``act(obs) -> actions`` and keep every step.

    Each round resets the env and records the first episode of worlds 0..n-1 (as many
    worlds as episodes are still missing), so an env of W worlds flies W episodes at
    once. ``seed`` reseeds the env first, which makes flights at different points of
    training start alike.
    """
    if episodes < 1:
        raise ValueError(f"episodes={episodes}: expected at least 1")
    if seed is not None:
        env.seed(seed)
    flights: list[Flight] = []
    while len(flights) < episodes:
        flights += _fly_round(env, act, min(env.n_worlds, episodes - len(flights)))
    return flights


def _fly_round(env: SwarmVecEnv, act: Callable[[np.ndarray], np.ndarray], n: int) -> list[Flight]:
    A, T = env.n_agents, int(env.params.max_steps)
    names = list(env.rewards.names)
    lidar = _has_scan(env)
    # float32 buffers for the first n worlds, preallocated so a step only copies.
    kin = np.empty((T + 1, n, A, 10), dtype=np.float32)  # p, v, q of the 13 state entries
    terms = np.zeros((T, n, A, len(names)), dtype=np.float32)
    reward = np.zeros((T, n, A), dtype=np.float32)
    passed = np.zeros((T, n, A), dtype=bool)
    collided = np.zeros((T, n, A), dtype=np.int8)
    scan = sectors = None
    obs = env.reset()
    # Taken before the first step: a world that ends may draw its next layout and track.
    snap = env.scene.snapshot(np.arange(n))
    kin[0] = env.state[:n, :, :10]
    if lidar:
        scan = np.empty((T + 1, n, A, env.sensor.scan.shape[-1]), dtype=np.float32)
        sectors = np.empty((T + 1, n, A, *env.sensor.sector_points.shape[-2:]), dtype=np.float32)
        scan[0] = env.sensor.scan[:n]
        sectors[0] = env.sensor.sector_points[:n]
    running = np.ones(n, dtype=bool)
    length = np.full(n, T, dtype=np.int64)
    reason = np.full(n, TIMEOUT, dtype=np.int64)
    for t in range(T):
        obs, _, _ = env.step_arrays(act(obs))
        kin[t + 1] = env.state[:n, :, :10]
        mine = env.done_worlds < n
        done = env.done_worlds[mine]
        # Finished worlds are already reset: their last step is in the terminal copies.
        kin[t + 1, done] = env.terminal_state[mine, :, :10]
        for k, values in enumerate(env.reward_term_values().values()):
            terms[t, :, :, k] = values[:n]
        reward[t] = env.reward[:n]
        passed[t] = env.passed[:n]
        collided[t] = env.collided[:n]
        if lidar:
            scan[t + 1] = env.sensor.scan[:n]
            sectors[t + 1] = env.sensor.sector_points[:n]
            # The sensor has already seen the next episode's start; keep the last scan.
            scan[t + 1, done] = scan[t, done]
            sectors[t + 1, done] = sectors[t, done]
        first = running[done]
        if first.any():
            w = done[first]
            length[w] = t + 1
            reason[w] = env.done_reasons[mine][first]
            running[w] = False
        if not running.any():
            break
    flights = []
    for w in range(n):
        L = int(length[w])
        flights.append(
            Flight(
                position=kin[: L + 1, w, :, 0:3].copy(),
                velocity=kin[: L + 1, w, :, 3:6].copy(),
                quaternion=kin[: L + 1, w, :, 6:10].copy(),
                terms={name: terms[:L, w, :, k].copy() for k, name in enumerate(names)},
                reward=reward[:L, w].copy(),
                passed=passed[:L, w].copy(),
                collided=collided[:L, w].copy(),
                reason=int(reason[w]),
                scan=None if scan is None else scan[: L + 1, w].copy(),
                sectors=None if sectors is None else sectors[: L + 1, w].copy(),
                scene=_world_scene(snap, w),
            )
        )
    return flights


def _world_scene(snap: dict[str, np.ndarray], w: int) -> dict[str, Any]:
    """World ``w``'s part of a :meth:`Scene.snapshot` of worlds 0..n-1."""
    row = w if len(snap["columns"]) > 1 else 0  # one row: the shared layout
    scene: dict[str, Any] = {k: v[w] for k, v in snap.items() if k not in ("columns", "n_columns")}
    scene["n_waypoints"] = int(scene["n_waypoints"])
    scene["columns"] = snap["columns"][row, : int(snap["n_columns"][row])]
    return scene


# -- writing -------------------------------------------------------------------------


def blueprint() -> Any:
    """The default layout: the 3D flight beside the reward terms, swarm metrics and events."""
    import rerun.blueprint as rrb

    return rrb.Blueprint(
        rrb.Horizontal(
            rrb.Spatial3DView(origin="world", name="flight"),
            rrb.Vertical(
                rrb.TimeSeriesView(origin="plots/reward", name="reward terms (weighted)"),
                rrb.Horizontal(
                    rrb.TimeSeriesView(origin="plots/speed", name="speed [m/s]"),
                    rrb.TimeSeriesView(origin="plots/min_distance", name="min distance [m]"),
                    rrb.TimeSeriesView(origin="plots/order", name="order (eq. 5.1)"),
                ),
                rrb.TextLogView(origin="events", name="events"),
                row_shares=[3, 2, 1],
            ),
            column_shares=[3, 2],
        ),
        rrb.TimePanel(timeline=TIME),
    )


def record_flights(
    env: SwarmVecEnv,
    act: Callable[[np.ndarray], np.ndarray],
    path: str | Path,
    episodes: int = 1,
    *,
    seed: int | None = None,
    title: str = "swarmkit flight",
    trail_stride: int = 5,
) -> list[Flight]:
    """Fly ``episodes`` episodes of ``env`` and write them into one ``.rrd`` at ``path``.

    The episodes come one after another on the ``sim_time`` (s) and ``step`` timelines;
    worlds 0..n-1 of the env fly n of them at once (see :func:`fly`). ``trail_stride``
    keeps every n-th past position in the trails (the newest is always drawn): a trail
    drawn anew each step costs memory quadratic in the episode length. The env is reset
    and stepped, so it must not be the one being trained. Returns the flights. No
    viewer is started.
    """
    flights = fly(env, act, episodes, seed=seed)
    write_recording(env, flights, path, title=title, trail_stride=trail_stride)
    return flights


def write_recording(
    env: SwarmVecEnv,
    flights: Sequence[Flight],
    path: str | Path,
    *,
    title: str = "swarmkit flight",
    trail_stride: int = 5,
) -> Path:
    """Write ``flights`` of ``env`` into one ``.rrd`` file at ``path``; returns the path."""
    import rerun as rr

    if trail_stride < 1:
        raise ValueError(f"trail_stride={trail_stride}: expected at least 1")
    path = Path(path)
    rec = rr.RecordingStream("swarmkit", recording_id=uuid.uuid4())
    # Rerun writes the file's index (its footer) last, when the stream closes: the file
    # takes its name once closed, so a reader never finds one without it.
    with atomic_path(path) as tmp:
        rec.save(tmp, default_blueprint=blueprint())
        # Only the simulation's own timelines: wall-clock log times would differ between
        # otherwise equal recordings and mean nothing to a reader.
        rec.set_log_time_enabled(False)
        rec.set_log_tick_enabled(False)
        try:
            rec.send_recording_name(title)
            _log_static(rec, env)
            offset = 0
            for e, flight in enumerate(flights):
                _log_flight(rec, env, flight, e, offset, trail_stride)
                offset += flight.length + 1
            rec.flush()
        finally:
            rec.disconnect()
    return path


def _nanoseconds(steps: np.ndarray | int, dt: float) -> np.ndarray:
    # Whole nanoseconds per step: step * dt in floats lands between nanoseconds
    # (0.02 * 205 = 4.1 s becomes 4.099999999 s), which readers round differently.
    return (np.asarray(steps, dtype=np.int64) * round(dt * 1e9)).astype("timedelta64[ns]")


def _times(steps: np.ndarray, dt: float) -> list[rr.TimeColumn]:
    import rerun as rr

    return [
        rr.TimeColumn(STEP, sequence=steps),
        rr.TimeColumn(TIME, duration=_nanoseconds(steps, dt)),
    ]


def _set_time(rec: rr.RecordingStream, step: int, dt: float) -> None:
    rec.set_time(STEP, sequence=int(step))
    rec.set_time(TIME, duration=_nanoseconds(step, dt))


def circle(centre: np.ndarray, normal: np.ndarray, radius: float, n: int = 64) -> np.ndarray:
    """Closed polyline (n + 1, 3) of a circle of ``radius`` around ``centre`` facing ``normal``."""
    normal = np.asarray(normal, dtype=np.float64)
    normal = normal / np.linalg.norm(normal)
    helper = np.array([0.0, 0.0, 1.0]) if abs(normal[2]) < 0.9 else np.array([1.0, 0.0, 0.0])
    u = np.cross(normal, helper)
    u /= np.linalg.norm(u)
    v = np.cross(normal, u)
    a = np.linspace(0.0, 2.0 * np.pi, n + 1)
    pts = centre + radius * (np.cos(a)[:, None] * u + np.sin(a)[:, None] * v)
    return pts.astype(np.float32)


def _quadrotor(radius: float) -> list[np.ndarray]:
    """An X-frame quadrotor inside the collision sphere: two arms and four rotor rings."""
    arm = 0.7 * radius / np.sqrt(2.0)
    tips = np.array([[arm, arm], [-arm, -arm], [arm, -arm], [-arm, arm]])
    strips = [
        np.array([[*tips[0], 0.0], [*tips[1], 0.0]], dtype=np.float32),
        np.array([[*tips[2], 0.0], [*tips[3], 0.0]], dtype=np.float32),
    ]
    for x, y in tips:
        strips.append(circle(np.array([x, y, 0.02]), np.array([0.0, 0.0, 1.0]), 0.3 * radius, 16))
    return strips


def _log_static(rec: rr.RecordingStream, env: SwarmVecEnv) -> None:
    """What stays for the whole file: world, waypoint circles, agent bodies, series styles."""
    import rerun as rr

    world = env.world
    lo = np.asarray(world.bounds_lo, dtype=np.float32)
    hi = np.asarray(world.bounds_hi, dtype=np.float32)
    rec.log("world", rr.ViewCoordinates.RIGHT_HAND_Z_UP, static=True)
    rec.log(
        "world/bounds",
        rr.Boxes3D(
            mins=[lo], sizes=[hi - lo], colors=[(120, 120, 160)], fill_mode="majorwireframe"
        ),
        static=True,
    )
    floor = np.array(
        [
            [lo[0], lo[1], lo[2]],
            [hi[0], lo[1], lo[2]],
            [hi[0], hi[1], lo[2]],
            [lo[0], hi[1], lo[2]],
        ],
        dtype=np.float32,
    )
    rec.log(
        "world/floor",
        rr.Mesh3D(
            vertex_positions=floor,
            triangle_indices=[[0, 1, 2], [0, 2, 3]],
            vertex_normals=np.tile([0.0, 0.0, 1.0], (4, 1)).astype(np.float32),
            albedo_factor=(90, 90, 90, 255),
        ),
        static=True,
    )
    # A layout or a track shared by every episode is drawn once for the whole file; per-world
    # layouts and random tracks are drawn at each episode's start (_log_scene).
    if not env.worlds.per_world:
        _log_obstacles(rec, env, world.columns if world.has_primitives else None, static=True)
    if env.track is not None:
        t = env.track
        _log_circles(rec, t.positions, t.normals, t.radii, static=True)
    r = env.params.agent_radius
    names = [f"agent {i}" for i in range(env.n_agents)]
    for i in range(env.n_agents):
        c = agent_colour(i)
        base = f"world/agents/{i}"
        rec.log(f"{base}/body/frame", rr.LineStrips3D(_quadrotor(r), colors=[c]), static=True)
        rec.log(
            f"{base}/body/axes",
            rr.Arrows3D(
                vectors=np.eye(3, dtype=np.float32) * r,
                colors=[(230, 60, 60), (60, 200, 60), (60, 100, 230)],
            ),
            static=True,
        )
        rec.log(f"{base}/trail", rr.LineStrips3D.from_fields(colors=[c], radii=[0.02]), static=True)
        rec.log(f"{base}/velocity", rr.Arrows3D.from_fields(colors=[c]), static=True)
        if _has_scan(env):
            rec.log(
                f"{base}/lidar/rays",
                rr.Points3D.from_fields(colors=[(*c, 140)], radii=[0.03]),
                static=True,
            )
            rec.log(
                f"{base}/lidar/sectors",
                rr.Arrows3D.from_fields(colors=[(255, 40, 40)], radii=[0.015]),
                static=True,
            )
    series = rr.SeriesLines(names=names, colors=[agent_colour(i) for i in range(env.n_agents)])
    for term in [*env.rewards.names, "total"]:
        rec.log(f"plots/reward/{term}", series, static=True)
    rec.log("plots/speed", series, static=True)
    rec.log("plots/min_distance", rr.SeriesLines(names=["min distance"]), static=True)
    rec.log("plots/order", rr.SeriesLines(names=["order"]), static=True)


def _yaw(q: np.ndarray) -> np.ndarray:
    """Heading of the body x axis (the LiDAR's ray 0) from w x y z quaternions, rad."""
    w, x, y, z = q[..., 0], q[..., 1], q[..., 2], q[..., 3]
    return np.arctan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z))


def _trails(p: np.ndarray, stride: int) -> list[np.ndarray]:
    """Per step, the positions flown so far: every ``stride``-th one and the newest."""
    out = []
    for t in range(len(p)):
        kept = p[: t + 1 : stride]
        out.append(kept if t % stride == 0 else np.concatenate([kept, p[t : t + 1]]))
    return out


def _log_obstacles(
    rec: rr.RecordingStream, env: SwarmVecEnv, columns: np.ndarray | None, static: bool
) -> None:
    """The obstacles: ``columns`` (k, 5) as cylinders, else the world's mesh, if any."""
    import rerun as rr

    lo, hi = env.world.bounds_lo, env.world.bounds_hi
    if columns is not None:
        if len(columns) == 0:  # a drawn layout may hold no column
            rec.log("world/obstacles", rr.Clear(recursive=False), static=static)
            return
        cols = np.asarray(columns, dtype=np.float64)
        # Columns may be given floor to sky; draw them inside the bounds.
        z0 = np.clip(cols[:, 3], lo[2], hi[2])
        z1 = np.clip(cols[:, 4], lo[2], hi[2])
        rec.log(
            "world/obstacles",
            rr.Cylinders3D(
                lengths=(z1 - z0).astype(np.float32),
                radii=cols[:, 2].astype(np.float32),
                centers=np.stack([cols[:, 0], cols[:, 1], 0.5 * (z0 + z1)], axis=1).astype(
                    np.float32
                ),
                colors=[(139, 110, 80)],
                fill_mode="solid",
            ),
            static=static,
        )
    elif env.world.mesh is not None:
        mesh: Any = env.world.mesh
        rec.log(
            "world/obstacles",
            rr.Mesh3D(
                vertex_positions=np.asarray(mesh.vertices, dtype=np.float32),
                triangle_indices=np.asarray(mesh.faces, dtype=np.uint32),
                vertex_normals=np.asarray(mesh.vertex_normals, dtype=np.float32),
                albedo_factor=(139, 110, 80, 255),
            ),
            static=static,
        )


def _log_circles(
    rec: rr.RecordingStream,
    positions: np.ndarray,
    normals: np.ndarray,
    radii: np.ndarray,
    static: bool,
    clear: int = 0,
) -> None:
    """One circle per waypoint, ``world/waypoints/<k>``; the next ``clear`` entities (the
    waypoints a longer track of an earlier episode had) are cleared."""
    import rerun as rr

    for k in range(len(positions)):
        rec.log(
            f"world/waypoints/{k}",
            rr.LineStrips3D(
                [circle(positions[k], normals[k], float(radii[k]))],
                radii=[0.03],
                labels=[f"waypoint {k}"],
            ),
            static=static,
        )
    for k in range(len(positions), len(positions) + clear):
        rec.log(f"world/waypoints/{k}", rr.Clear(recursive=False), static=static)


def _log_scene(rec: rr.RecordingStream, env: SwarmVecEnv, f: Flight, offset: int) -> None:
    """At an episode's start, the layout and track of its world when they are its own."""
    _set_time(rec, offset, env.params.dt)
    s = f.scene
    if env.worlds.per_world:
        _log_obstacles(rec, env, s["columns"], static=False)
    if env.track is None:
        k = s["n_waypoints"]
        _log_circles(
            rec, s["wp_position"][:k], s["wp_normal"][:k], s["wp_radius"][:k], static=False,
            clear=env.max_waypoints - k,
        )  # fmt: skip


def _log_flight(
    rec: rr.RecordingStream,
    env: SwarmVecEnv,
    f: Flight,
    episode: int,
    offset: int,
    trail_stride: int,
) -> None:
    import rerun as rr

    dt = env.params.dt
    A, T = env.n_agents, f.length
    frames = _times(offset + np.arange(T + 1), dt)  # states at steps 0..T
    steps = _times(offset + 1 + np.arange(T), dt)  # what steps 1..T produced

    # A new episode: its world's map, and the collision spheres of the last one go.
    _log_scene(rec, env, f, offset)
    _set_time(rec, offset, dt)
    for i in range(A):
        rec.log(f"world/agents/{i}/body/collision", rr.Clear(recursive=False))

    for i in range(A):
        base = f"world/agents/{i}"
        q = f.quaternion[:, i]
        rec.send_columns(
            f"{base}/body",
            frames,
            # Rerun's quaternions are x y z w, the env's w x y z.
            rr.Transform3D.columns(translation=f.position[:, i], quaternion=q[:, [1, 2, 3, 0]]),
        )
        rec.send_columns(
            f"{base}/velocity",
            frames,
            rr.Arrows3D.columns(origins=f.position[:, i], vectors=f.velocity[:, i]),
        )
        rec.send_columns(
            f"{base}/trail",
            frames,
            rr.LineStrips3D.columns(strips=_trails(f.position[:, i], trail_stride)),
        )
        if f.scan is not None and f.sectors is not None:
            n_rays = f.scan.shape[-1]
            heading = _yaw(q)[:, None] + 2.0 * np.pi * np.arange(n_rays) / n_rays  # ray k
            r = f.scan[:, i]
            ends = np.empty((T + 1, n_rays, 3), dtype=np.float32)
            ends[..., 0] = f.position[:, i, None, 0] + r * np.cos(heading)
            ends[..., 1] = f.position[:, i, None, 1] + r * np.sin(heading)
            ends[..., 2] = f.position[:, i, None, 2]
            rec.send_columns(
                f"{base}/lidar/rays",
                frames,
                rr.Points3D.columns(positions=ends.reshape(-1, 3)).partition(
                    np.full(T + 1, n_rays)
                ),
            )
            m = f.sectors.shape[2]
            rec.send_columns(
                f"{base}/lidar/sectors",
                frames,
                rr.Arrows3D.columns(
                    origins=np.repeat(f.position[:, i], m, axis=0),
                    vectors=f.sectors[:, i].reshape(-1, 3),
                ).partition(np.full(T + 1, m)),
            )

    for term, values in f.terms.items():
        rec.send_columns(f"plots/reward/{term}", steps, rr.Scalars.columns(scalars=values))
    rec.send_columns("plots/reward/total", steps, rr.Scalars.columns(scalars=f.reward))
    speed = np.linalg.norm(f.velocity, axis=-1)
    rec.send_columns("plots/speed", frames, rr.Scalars.columns(scalars=speed))
    if A > 1:
        closest = pairwise_distances(f.position).min(axis=1)
        rec.send_columns("plots/min_distance", frames, rr.Scalars.columns(scalars=closest))
    rec.send_columns("plots/order", frames, rr.Scalars.columns(scalars=order(f.velocity)))

    _log_waypoints(rec, env, f, offset)
    _log_collisions(rec, env, f, offset)
    _log_events(rec, env, f, episode, offset)


def _log_waypoints(rec: rr.RecordingStream, env: SwarmVecEnv, f: Flight, offset: int) -> None:
    """Each waypoint's colour: open at the start, then as agents get through it."""
    import rerun as rr

    K, A = f.scene["n_waypoints"], env.n_agents
    # Agents pass waypoints in order, so the k-th pass of an agent is waypoint k.
    through = np.zeros((f.length, K), dtype=np.int64)  # agents through waypoint k after step t
    count = np.cumsum(f.passed, axis=0)  # (T, A) waypoints passed by each agent so far
    for k in range(K):
        through[:, k] = (count > k).sum(axis=1)
    for k in range(K):
        changed = np.flatnonzero(np.diff(through[:, k], prepend=0) != 0)
        colours = [_WAYPOINT_OPEN]
        for t in changed:
            colours.append(_WAYPOINT_ALL if through[t, k] == A else _WAYPOINT_SOME)
        at = np.concatenate([[offset], offset + 1 + changed])
        rec.send_columns(
            f"world/waypoints/{k}",
            _times(at, env.params.dt),
            rr.LineStrips3D.columns(colors=np.array(colours, dtype=np.uint8)),
        )


def _log_collisions(rec: rr.RecordingStream, env: SwarmVecEnv, f: Flight, offset: int) -> None:
    """The collision sphere of every agent at the steps it touches something."""
    import rerun as rr

    r = env.collision_radius
    for t, i in zip(*np.nonzero(f.collided)):
        _set_time(rec, offset + 1 + int(t), env.params.dt)
        rec.log(
            f"world/agents/{i}/body/collision",
            rr.Ellipsoids3D(
                half_sizes=[[r, r, r]],
                colors=[_COLLISION],
                fill_mode="solid",
                labels=[END_REASONS[f.collided[t, i]]],
            ),
        )


def _collision_text(codes: np.ndarray) -> str:
    parts = []
    for code, what in (
        (OBSTACLE, "collision with an obstacle"),
        (AGENT, "collision between agents"),
        (BOUNDS, "left the bounds or touched the floor"),
    ):
        who = np.flatnonzero(codes == code)
        if len(who):
            label = "agent" if len(who) == 1 else "agents"
            parts.append(f"{what}: {label} {', '.join(map(str, who))}")
    return "; ".join(parts)


def _log_events(
    rec: rr.RecordingStream, env: SwarmVecEnv, f: Flight, episode: int, offset: int
) -> None:
    import rerun as rr

    dt, K = env.params.dt, f.scene["n_waypoints"]
    at = [offset]
    layout = f", layout seed {f.scene['layout_seed']}" if env.worlds.per_world else ""
    track = "random" if env.track is None else env.track.name
    if env.track is None:
        track += f" (seed {f.scene['track_seed']})"
    text = [
        f"episode {episode} starts: {env.n_agents} agents, world {env.world.name}{layout}, "
        f"track {track} ({K} waypoint{'s' if K != 1 else ''})"
    ]
    level = ["INFO"]
    count = np.zeros(env.n_agents, dtype=np.int64)
    for t in range(f.length):
        for i in np.flatnonzero(f.passed[t]):
            at.append(offset + 1 + t)
            text.append(f"agent {i} passed waypoint {count[i]} ({count[i] + 1} of {K})")
            level.append("INFO")
            count[i] += 1
        if f.collided[t].any():
            at.append(offset + 1 + t)
            text.append(_collision_text(f.collided[t]))
            level.append("WARN")
    end = offset + f.length
    seconds = f.length * dt
    if f.reason == SUCCESS:
        text.append(f"success: every agent passed every waypoint in {seconds:.2f} s")
        level.append("INFO")
    elif f.reason == TIMEOUT:
        text.append(f"time-out after {f.length} steps ({seconds:.2f} s)")
        level.append("WARN")
    else:
        text.append(f"episode ends by {END_REASONS[f.reason]} after {seconds:.2f} s")
        level.append("ERROR")
    at.append(end)
    rec.send_columns(
        "events",
        _times(np.array(at), dt),
        rr.TextLog.columns(text=text, level=level),
    )


# -- training ------------------------------------------------------------------------


def recording_config(cfg: Mapping[str, Any], n_worlds: int = 1) -> dict:
    """``cfg`` (plain) for recorded flights: ``n_worlds`` worlds starting at the track's start."""
    from swarmkit.apps.evaluate import episodes_config

    plain = episodes_config(cfg, n_worlds)  # every recorded episode starts at the track's start
    if "full_scan" in plain.get("sensor", {}):  # draw every ray at its true range
        plain["sensor"] = {**plain["sensor"], "full_scan": True}
    return plain


class RecordingCallback(BaseCallback):
    """Records one deterministic flight every ``every_updates`` policy updates.

    Each rollout is followed by one PPO update, so ``_on_rollout_end`` counts updates;
    a flight is recorded when the updates done so far are a multiple of
    ``every_updates`` (0 included: the untrained policy) and once more at the end of
    training. Files go to ``<run_dir>/recordings/flight_<timesteps>.rrd`` (timesteps
    zero-padded so that they sort). Observations pass through the training
    ``VecNormalize``'s ``normalize_obs`` when there is one. Every flight is reseeded
    alike, so the files of a run show the same starts. ``eval_env`` is best one world
    (see :func:`recording_config`); world 0 is recorded.
    """

    def __init__(
        self,
        eval_env: SwarmVecEnv,
        run_dir: Path,
        every_updates: int,
        episodes: int = 1,
        verbose: int = 0,
    ) -> None:
        super().__init__(verbose)
        if every_updates < 0:
            raise ConfigError(
                f"train.record_every={every_updates}: expected policy updates >= 0 (0: never)"
            )
        if episodes < 1:
            raise ConfigError(f"episodes={episodes}: expected at least 1 recorded episode")
        self.eval_env = eval_env
        self.run_dir = Path(run_dir)
        self.every = int(every_updates)
        self.episodes = int(episodes)
        self.seed = int(eval_env.seed_value)
        self.updates = 0
        self.last_at: int | None = None
        self.written: list[Path] = []

    def _init_callback(self) -> None:
        # A mismatch shows here, when training starts, not at the first flight.
        want, got = self.model.observation_space.shape, self.eval_env.observation_space.shape
        if want != got:
            raise ConfigError(
                f"recording env: the policy observes {want[0]} values but the env gives "
                f"{got[0]}; build it from the training config (recording_config)"
            )

    def _on_step(self) -> bool:
        return True

    def _on_rollout_end(self) -> None:
        if self.every and self.updates % self.every == 0:
            self.record()
        self.updates += 1

    def _on_training_end(self) -> None:
        if self.every and self.last_at != self.num_timesteps:
            self.record()

    def act(self, obs: np.ndarray) -> np.ndarray:
        """Deterministic actions of the current model."""
        venv = self.model.get_env()
        if venv is not None and hasattr(venv, "normalize_obs"):
            obs = venv.normalize_obs(obs)
        return self.model.predict(obs, deterministic=True)[0]

    def record(self) -> Path:
        """Write one flight of the current policy; returns the file."""
        path = self.run_dir / "recordings" / f"flight_{self.num_timesteps:012d}.rrd"
        record_flights(
            self.eval_env,
            self.act,
            path,
            self.episodes,
            seed=self.seed,
            title=f"{self.num_timesteps:,} steps, {self.updates} updates",
        )
        self.last_at = self.num_timesteps
        self.written.append(path)
        if self.verbose:
            print(f"recorded {path}")
        return path


# -- the commands --------------------------------------------------------------------


def _given(args: Sequence[str], key: str) -> bool:
    return any(a.lstrip("+").startswith(f"{key}=") for a in args)


def record_command(args: list[str]) -> int:
    """``swarmkit record run=<dir> | controller=<name> [episodes=1] [out=flight.rrd] [...]``."""
    from swarmkit.apps.cli import run_hydra_app
    from swarmkit.apps.export import expand_policy
    from swarmkit.apps.overrides import refuse_unhonoured
    from swarmkit.apps.runs import TEST_OVERRIDES, TRAINING_ONLY, expand_run

    refuse_unhonoured("record", args)
    _, args = expand_run(args, "run", TEST_OVERRIDES, TRAINING_ONLY)
    args = expand_policy(args)
    # The config's `episodes` (100) is sized for `swarmkit eval`; a recording is one
    # flight unless asked for more.
    if not _given(args, "episodes"):
        args.append("episodes=1")
    # No Hydra output folder of its own: the recording is the output, and nothing is
    # written beside it (the current folder exists already; out= may lie anywhere).
    hydra = ["hydra.run.dir=.", "hydra.output_subdir=null", "hydra/job_logging=none"]
    return run_hydra_app("record", _record_task, [*hydra, *args])


def _record_task(cfg: Any) -> None:
    from swarmkit.apps.evaluate import describe_worlds
    from swarmkit.apps.export import policy_config
    from swarmkit.apps.runs import actor, check_actor, check_episodes
    from swarmkit.core.env import to_plain

    plain = policy_config(to_plain(cfg))
    check_actor(plain, "record")
    episodes = check_episodes(plain, 1)
    out = Path(str(plain.get("out") or "flight.rrd")).expanduser().resolve()
    if out.suffix != ".rrd":
        raise ConfigError(f"out={out}: a Rerun recording needs the suffix .rrd")
    env = SwarmVecEnv(recording_config(plain, min(episodes, MAX_RECORD_WORLDS)))
    act, title, _ = actor(plain, env, "record")
    flights = record_flights(
        env, act, out, episodes, title=f"{title} on {describe_worlds(env)}"
    )
    ends = ", ".join(
        f"{name} {sum(f.reason == code for f in flights)}"
        for code, name in enumerate(END_REASONS)
        if any(f.reason == code for f in flights)
    )
    steps = sum(f.length for f in flights)
    print(
        f"wrote {out}: {len(flights)} episode(s), {steps} steps, ended by {ends}, "
        f"{out.stat().st_size / 1e6:.1f} MB"
    )
    print(f"view with: swarmkit view {shlex.quote(str(out))}")


def viewer_binary() -> list[str]:
    """How to start the viewer binary that ships with the installed rerun-sdk.

    The binary is called directly where it lies: ``python -m rerun_cli`` would run it as a
    child that outlives its parent when the parent alone is stopped. The viewer thus
    always matches the SDK that wrote the file.
    """
    import os

    override = os.environ.get("RERUN_CLI_PATH")
    if override:
        return [override]
    try:
        import rerun_cli
    except ImportError:
        return [sys.executable, "-m", "rerun_cli"]
    binary = Path(rerun_cli.__file__).with_name("rerun.exe" if os.name == "nt" else "rerun")
    return [str(binary)] if binary.is_file() else [sys.executable, "-m", "rerun_cli"]


LOCALHOST = "127.0.0.1"  # where the viewer listens unless --bind says otherwise


def viewer_command(
    path: Path,
    web: bool = False,
    web_port: int = 9090,
    grpc_port: int = 9876,
    bind: str = LOCALHOST,
) -> list[str]:
    """The command line of rerun-sdk's viewer for ``path``: a window, or served to a browser.

    Both start a gRPC server (the window's too, on ``grpc_port``), which Rerun binds to
    every interface unless told; ``bind`` keeps it, and the web server, on this machine.
    """
    cmd = [*viewer_binary(), "--bind", bind, "--port", str(grpc_port)]
    if web:
        cmd += ["--web-viewer", "--web-viewer-port", str(web_port)]
    return [*cmd, str(path)]


def web_address(web_port: int = 9090, grpc_port: int = 9876, bind: str = LOCALHOST) -> str:
    """Where the web viewer started by ``swarmkit view --web`` shows the recording."""
    host = bind
    if bind in ("0.0.0.0", "::"):  # every interface: this machine's name reaches it
        import socket

        host = socket.gethostname()
    elif ":" in bind:
        host = f"[{bind}]"
    proxy = f"rerun%2Bhttp%3A%2F%2F{host.replace(':', '%3A')}%3A{grpc_port}%2Fproxy"
    return f"http://{host}:{web_port}/?url={proxy}"


RRD_MAGIC = b"RRF"  # the first bytes of every .rrd file ("RRF2" since Rerun 0.23)


def check_recording(path: Path) -> None:
    """Refuse a file the viewer cannot show: not a Rerun recording, or cut short.

    ``rerun rrd verify`` of the installed SDK decodes the whole file, so a truncated or
    damaged recording is named here rather than half shown.
    """
    with open(path, "rb") as f:
        head = f.read(len(RRD_MAGIC))
    if head != RRD_MAGIC:
        raise ConfigError(
            f"view: {path} is not a Rerun recording (it does not start with {RRD_MAGIC!r}); "
            "give a .rrd file `swarmkit record` wrote"
        )
    done = subprocess.run(
        [*viewer_binary(), "rrd", "verify", str(path)], capture_output=True, text=True
    )
    if done.returncode != 0:
        lines = [ln.strip() for ln in (done.stderr + done.stdout).splitlines() if ln.strip()]
        reason = next((ln for ln in lines if not ln.startswith("Error:")), "verify failed")
        raise ConfigError(f"view: {path} is damaged or cut short: {reason}")


def has_display() -> bool:
    """Whether a window can open: always on macOS and Windows, on X11 or Wayland elsewhere."""
    import os

    if sys.platform in ("darwin", "win32"):
        return True
    return any(os.environ.get(v) for v in ("DISPLAY", "WAYLAND_DISPLAY", "WAYLAND_SOCKET"))


NO_DISPLAY = "no display to open the viewer's window on"


def view_command(args: list[str]) -> int:
    """``swarmkit view <file.rrd> [--web] [--bind ADDR]``: open a recording in Rerun's viewer."""
    web = "--web" in args
    rest = [a for a in args if a != "--web"]
    bind = LOCALHOST
    if "--bind" in rest:
        i = rest.index("--bind")
        if i + 1 >= len(rest) or rest[i + 1].startswith("-"):
            raise ConfigError("view: --bind needs an address, such as 0.0.0.0 (every interface)")
        bind = rest[i + 1]
        del rest[i : i + 2]
    flags = [a for a in rest if a.startswith("-")]
    paths = [a for a in rest if not a.startswith("-")]
    if flags or len(paths) != 1:
        raise ConfigError(
            "view takes one .rrd file and optionally --web and --bind ADDR, got "
            f"{' '.join(args) or 'nothing'!r}"
        )
    _check_bind(bind)
    path = Path(paths[0]).expanduser().resolve()
    if not path.is_file():
        raise ConfigError(f"view: {path} does not exist; give a .rrd file `swarmkit record` wrote")
    check_recording(path)
    if not web and not has_display():
        raise ConfigError(
            f"view: {NO_DISPLAY} (DISPLAY and WAYLAND_DISPLAY are unset); serve it to a "
            f"browser instead: swarmkit view {shlex.quote(str(path))} --web"
        )
    if bind != LOCALHOST:
        print(
            f"warning: --bind {bind}: the viewer's servers (ports 9876 and, with --web, 9090) "
            "accept connections from other machines; anyone who reaches them sees the "
            "recording and can send data to the viewer",
            file=sys.stderr,
        )
    if web:
        print(f"serving {path.name} to the web viewer at {web_address(bind=bind)} (Ctrl-C stops)")
    return run_viewer(viewer_command(path, web, bind=bind), web)


def _check_bind(bind: str) -> None:
    import ipaddress

    try:
        ipaddress.ip_address(bind)
    except ValueError:
        raise ConfigError(
            f"view: --bind {bind}: expected an IP address of this machine, such as "
            f"{LOCALHOST} (the default) or 0.0.0.0 (every interface)"
        ) from None


def run_viewer(cmd: list[str], web: bool) -> int:
    """Run the viewer, passing its messages on; a window that cannot open ends in one line.

    The viewer reports a missing display (winit's event loop failing) as a Rust error
    deep in its own log; that line is held back and said in swarmkit's words instead.
    """
    proc = subprocess.Popen(cmd, stderr=subprocess.PIPE, text=True, errors="replace")
    assert proc.stderr is not None
    failed = None
    try:
        for line in proc.stderr:
            if "winit" in line and "EventLoopError" in line:
                failed = line.strip()
                continue
            sys.stderr.write(line)
        code = proc.wait()
    except KeyboardInterrupt:  # the viewer got the same Ctrl-C and ends by itself
        return proc.wait()
    if failed is not None and not web:
        reason = failed.rsplit(": ", 1)[-1]
        raise ConfigError(f"view: {NO_DISPLAY} ({reason}); serve it to a browser with --web")
    return code

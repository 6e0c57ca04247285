"""Per-world layouts and random tracks: each world flies its own map, checked against
that map's own geometry."""

from __future__ import annotations

import numpy as np
import pytest

import swarmkit
from swarmkit.core.errors import ConfigError
from swarmkit.core.procedural import HELD_OUT_START, RandomTrackParams
from swarmkit.core.world import column_sdf

LIDAR = ["sensor=lidar", "reward.obstacle_avoidance.variant=lidar"]
PER_WORLD = [*LIDAR, "world.layouts=per_world", "world.track=random"]


def _flown(overrides, steps=60, seed=4):
    env = swarmkit.make_env(overrides)
    rng = np.random.default_rng(seed)
    hover = env.dynamics.hover_action()
    frames = []
    for _ in range(steps):
        obs, rew, done = env.step_arrays(hover + 0.3 * rng.standard_normal((env.num_envs, 4)))
        frames.append((obs.copy(), rew.copy(), done.copy(), env.state.copy()))
    return env, frames


def test_every_world_draws_a_layout_of_its_own():
    env = swarmkit.make_env([*PER_WORLD, "env.n_worlds=64"])
    b = env.worlds
    assert b.per_world and b.columns.shape == (64, 100, 5)
    assert (b.n_columns == 100).all()
    assert len(set(b.layout_seed.tolist())) == 64
    assert (b.layout_seed >= 0).all() and (b.layout_seed < HELD_OUT_START).all()
    # No two worlds share a layout: their column sets differ.
    keys = {np.round(b.world_columns(w)[:, :2], 9).tobytes() for w in range(64)}
    assert len(keys) == 64
    # Every layout keeps its track clear: no column within world.clearance (1 m) of a start.
    for w in range(64):
        cols = b.world_columns(w)
        gap = np.hypot(
            cols[:, None, 0] - b.starts[w, None, :, 0], cols[:, None, 1] - b.starts[w, None, :, 1]
        ) - cols[:, None, 2]
        assert gap.min() >= 1.0 - 1e-9


def test_the_same_seed_gives_the_same_layouts_and_rollout_bit_for_bit():
    over = [*PER_WORLD, "env.n_worlds=8", "env.max_steps=30", "seed=3"]
    a, fa = _flown(over)
    b, fb = _flown(over)
    assert np.array_equal(a.worlds.columns, b.worlds.columns)
    for x, y in zip(fa, fb):
        for u, v in zip(x, y):
            assert np.array_equal(u, v)
    # Episodes of 30 steps in 60: every world has drawn a second layout by now.
    c, _ = _flown([*PER_WORLD, "env.n_worlds=8", "env.max_steps=30", "seed=4"])
    assert not np.array_equal(a.worlds.layout_seed, c.worlds.layout_seed)


def _exact_ranges(columns, position, yaw, n_rays, max_range):
    """Brute force: every ray against every column, by the quadratic formula."""
    angles = yaw + 2 * np.pi * np.arange(n_rays) / n_rays
    out = np.full(n_rays, max_range)
    for r, ang in enumerate(angles):
        d = np.array([np.cos(ang), np.sin(ang)])
        for x, y, rad, z0, z1 in columns:
            if not z0 <= position[2] <= z1 or rad <= 0:
                continue
            f = position[:2] - [x, y]
            b = f @ d
            c = f @ f - rad * rad
            disc = b * b - c
            if disc >= 0:
                t = -b - np.sqrt(disc)
                if 0 < t < out[r]:
                    out[r] = t
    return out


def test_lidar_and_collisions_in_every_world_follow_its_own_columns():
    env, _ = _flown([*PER_WORLD, "env.n_worlds=6", "sensor.full_scan=true"], steps=5)
    b, p = env.worlds, env.sensor.params
    state = env.state
    for w in range(6):
        cols = b.world_columns(w)
        # The env's obstacle distance of each agent is the exact distance to its own world.
        exact = np.empty(env.n_agents)
        column_sdf(np.ascontiguousarray(cols), state[w, :, 0:3].copy(), exact)
        assert np.allclose(env.esdf[w], exact, atol=1e-9)
        for a in range(env.n_agents):
            q = state[w, a, 6:10]
            yaw = np.arctan2(2 * (q[0] * q[3] + q[1] * q[2]), 1 - 2 * (q[2] ** 2 + q[3] ** 2))
            want = _exact_ranges(cols, state[w, a, 0:3], yaw, p.n_rays, p.max_range)
            assert np.allclose(env.sensor.scan[w, a], want, atol=1e-4), (w, a)
    # The worlds differ, so their scans do too.
    assert not np.allclose(env.sensor.scan[0], env.sensor.scan[1])


def test_drawn_layouts_are_sorted_and_their_distances_equal_every_column_bit_for_bit():
    env = swarmkit.make_env(
        [*PER_WORLD, "env.n_worlds=64", "world.n_columns=[0,120]"]
        + ["world.column_radius=[0.1,0.6]"]
    )
    b = env.worlds
    assert (np.diff(b.columns[:, :, 0], axis=1) >= 0).all()  # every layout sorted by x
    assert np.array_equal(b.max_radius, b.columns[:, :, 2].max(axis=1))
    rng = np.random.default_rng(1)
    # Points all over the bounds, at, inside and above columns, beside the parked rows.
    pts = rng.uniform(b.bounds_lo[0] - 2, b.bounds_hi[0] + 2, (64, 300, 3))
    pts[..., 2] = rng.uniform(-2.0, 7.0, (64, 300))
    for w in range(64):
        cols = b.world_columns(w)
        if len(cols):
            pts[w, :40, :2] = cols[rng.integers(len(cols), size=40), :2]  # on an axis
            on = rng.integers(len(cols), size=40)
            pts[w, 40:80, 0] = cols[on, 0] + cols[on, 2]  # on a surface
            pts[w, 40:80, 1] = cols[on, 1]
    got = b.obstacle_distance(np.arange(64), pts)
    for w in range(64):
        want = np.empty(300)
        column_sdf(np.ascontiguousarray(b.columns[w]), np.ascontiguousarray(pts[w]), want)
        assert np.array_equal(got[w], want), w


def test_columns_of_different_heights_keep_their_exact_distances():
    """A layout whose columns do not share one height range (no generator draws one
    today) is read through its full rows, not the packed copy: still exact."""
    from swarmkit.core.world import pack_layouts

    env = swarmkit.make_env([*PER_WORLD, "env.n_worlds=16"])
    b = env.worlds
    rng = np.random.default_rng(5)
    mixed = np.arange(0, 16, 2)  # every other world gets columns of mixed heights
    for w in mixed:
        n = len(b.world_columns(w))
        b.columns[w, :n, 3] = rng.uniform(0.0, 1.0, n)  # z_min
        b.columns[w, :n, 4] = rng.uniform(1.2, 3.0, n)  # z_max
    pack_layouts(b.columns, np.arange(16, dtype=np.int64), b.packed, b.zspan)
    assert np.isnan(b.zspan[mixed]).all() and not np.isnan(b.zspan[1::2]).any()
    pts = rng.uniform(b.bounds_lo[0] - 1, b.bounds_hi[0] + 1, (16, 400, 3))
    pts[..., 2] = rng.uniform(-0.5, 3.5, (16, 400))  # below, beside and above the columns
    got = b.obstacle_distance(np.arange(16), pts)
    for w in range(16):
        want = np.empty(400)
        column_sdf(np.ascontiguousarray(b.columns[w]), np.ascontiguousarray(pts[w]), want)
        assert np.array_equal(got[w], want), w


def test_ten_thousand_random_tracks_keep_their_clearance_and_bounds():
    """Tracks drawn around the thesis's fixed map (seed 0): starts and waypoint centres
    1 m from every column, starts 1 m inside the bounds, waypoint disks 1 m + radius."""
    env = swarmkit.make_env(["env.n_worlds=10000", "world.track=random", "reset=start"])
    world, rt, b = env.world, RandomTrackParams(), env.worlds
    assert not b.per_world and world.columns.shape == (100, 5)
    assert (b.track_seed >= 0).all()
    counts = b.n_waypoints
    assert counts.min() == 1 and counts.max() == 4
    starts = b.starts.reshape(-1, 3)
    d = np.empty(len(starts))
    column_sdf(world.columns, starts, d)
    assert d.min() >= rt.clearance
    lo, hi = world.bounds_lo, world.bounds_hi
    assert ((starts > lo + 1.0) & (starts < hi - 1.0)).all()
    mask = np.arange(4)[None] < counts[:, None]
    wps = b.wp_position[mask]
    dw = np.empty(len(wps))
    column_sdf(world.columns, wps, dw)
    assert dw.min() >= rt.clearance
    wall = 1.0 + rt.waypoint_radius
    assert ((wps[:, :2] > lo[:2] + wall) & (wps[:, :2] < hi[:2] - wall)).all()
    # Segments are 4 to 8 m long and unit normals point along the path.
    legs = np.diff(np.concatenate([b.start_centre[:, None], b.wp_position], axis=1), axis=1)
    lengths = np.linalg.norm(legs, axis=-1)[mask]
    assert lengths.min() >= 4.0 - 1e-9 and lengths.max() <= 8.0 + 1e-9
    assert np.allclose(np.linalg.norm(b.wp_normal[mask], axis=-1), 1.0)


def test_a_track_that_cannot_be_placed_names_what_to_relax():
    with pytest.raises(ConfigError, match="world.random_track.segment_length"):
        swarmkit.make_env(
            [*PER_WORLD, "env.n_worlds=2", "world.random_track.segment_length=[60,80]"]
        )


def test_columns_that_do_not_fit_name_the_count():
    env = swarmkit.make_env([*PER_WORLD, "env.n_worlds=2"])
    # 30 m around every track: no point of the 20 x 20 m area is left for a column.
    env.world.params.clearance = 30.0
    with pytest.raises(ConfigError, match=r"world\.n_columns: .* seed 7 .* clearance 30\.0 m"):
        env.world.draw_layouts(env.worlds, np.array([0, 1]), np.array([7, 8]))


def test_ranges_draw_the_density_and_size_per_layout():
    env = swarmkit.make_env(
        [*PER_WORLD, "env.n_worlds=32", "world.n_columns=[60,120]"]
        + ["world.column_radius=[0.15,0.3]"]
    )
    b = env.worlds
    assert b.columns.shape[1] == 120
    assert 60 <= b.n_columns.min() < b.n_columns.max() <= 120
    radii = np.concatenate([b.world_columns(w)[:, 2] for w in range(32)])
    assert radii.min() >= 0.15 and radii.max() <= 0.3 and radii.std() > 0.02


def test_a_checkpoint_is_restored_in_the_layout_it_was_saved_in():
    env = swarmkit.make_env(
        [*PER_WORLD, "env.n_worlds=16", "reset=checkpoint", "reset.p_save=1.0"]
        + ["reset.p_reset=1.0", "world.random_track.n_waypoints=[2,2]"]
    )
    ck = env.reset_strategy
    # Put each swarm just before its first waypoint, side by side across the disk, flying
    # through it at 5 m/s: one step takes every agent through.
    b = env.worlds
    n = b.wp_normal[:, 0]
    lateral = np.cross([0.0, 0.0, 1.0], n)
    lateral /= np.linalg.norm(lateral, axis=1, keepdims=True)
    across = (np.arange(4) - 1.5)[None, :, None] * 0.7 * lateral[:, None]
    env.state[:, :, 0:3] = (b.wp_position[:, 0] - 0.05 * n)[:, None] + across
    env.state[:, :, 3:6] = 5.0 * n[:, None]
    env.step_arrays(np.tile(env.dynamics.hover_action(), (env.num_envs, 1)))
    assert (env.wp_index == 1).all() and ck.count[0, 0] == 16
    saved_seeds = set(ck.layout_seed[0, 0, : ck.count[0, 0]].tolist())
    worlds = np.arange(16)
    env.reset_worlds(worlds)
    # Every world restarted from a checkpoint, in the layout the checkpoint was saved in.
    assert set(b.layout_seed.tolist()) <= saved_seeds
    fresh = swarmkit.make_env(
        [*PER_WORLD, "env.n_worlds=1", f"world.layout_seed={int(b.layout_seed[0])}"]
        + ["world.random_track.n_waypoints=[2,2]"]
    )
    assert np.array_equal(fresh.worlds.world_columns(0), b.world_columns(0))
    assert (env.wp_index == 1).all()  # restored past the first waypoint


def test_named_tracks_fly_fresh_layouts_around_them():
    env = swarmkit.make_env([*LIDAR, "world.layouts=per_world", "world.track=3", "env.n_worlds=4"])
    b = env.worlds
    assert (b.track_seed == -1).all() and (b.n_waypoints == 2).all()
    assert np.array_equal(b.wp_position[0], env.world.track.positions)
    assert not np.array_equal(b.world_columns(0), b.world_columns(1))


def test_a_sensor_that_reads_one_world_is_refused_with_per_world_layouts():
    with pytest.raises(ConfigError, match="tracer"):
        swarmkit.make_env([*PER_WORLD, "env.n_worlds=2", "sensor.tracer=esdf"])


def test_a_density_range_from_no_columns_traces_the_columns_each_world_draws():
    # The base layout of a [0, 3] range has no columns, yet the worlds that draw some must
    # see them, and the ones that draw none read every ray at the sensor's range.
    env, _ = _flown(
        [*PER_WORLD, "env.n_worlds=24", "world.n_columns=[0,3]", "sensor.full_scan=true"], steps=3
    )
    b, p, state = env.worlds, env.sensor.params, env.state
    assert b.n_columns.min() == 0 and b.n_columns.max() == 3
    assert np.all(env.sensor.scan[b.n_columns == 0] == np.float32(p.max_range))
    hits = 0
    for w in np.flatnonzero(b.n_columns > 0):
        for a in range(env.n_agents):
            q = state[w, a, 6:10]
            yaw = np.arctan2(2 * (q[0] * q[3] + q[1] * q[2]), 1 - 2 * (q[2] ** 2 + q[3] ** 2))
            want = _exact_ranges(b.world_columns(w), state[w, a, 0:3], yaw, p.n_rays, p.max_range)
            assert np.allclose(env.sensor.scan[w, a], want, atol=1e-4), (w, a)
            hits += int((want < p.max_range).sum())
    assert hits > 0  # some rays met a column, so the comparison tested a trace


def test_a_world_with_one_layout_refuses_per_world():
    with pytest.raises(ConfigError, match="one fixed layout"):
        swarmkit.make_env(["world=empty", "world.track=line", *LIDAR, "world.layouts=per_world"])

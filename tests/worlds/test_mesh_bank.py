"""A bank of meshes: each parallel world flies one of its maps and sees only that map."""

from __future__ import annotations

import numpy as np
import pytest

import swarmkit
from swarmkit.core.errors import ConfigError

LIDAR = ["sensor=lidar", "reward.obstacle_avoidance.variant=lidar", "sensor.full_scan=true",
         "sensor.n_rays=72"]  # ray 9 looks along 45 degrees


def _bank(paths, *extra):
    return [
        "world=mesh_bank",
        f"world.paths=[{','.join(paths)}]",
        "world.track=random",
        "world.random_track.n_waypoints=[1,1]",
        "world.random_track.segment_length=[3,5]",
        "world.floor_z=0",
        "world.esdf_spacing=0.1",
        "env.n_agents=2",
        *LIDAR,
        *extra,
    ]


def test_each_world_sees_its_own_map(two_maps):
    env = swarmkit.make_env(_bank(two_maps, "env.n_worlds=12", "world.layout_seed=0"))
    b = env.worlds
    assert b.grids.shape[0] == 2 and b.per_world
    # layout seeds 0..11 in order: map seed % 2.
    assert b.layout.tolist() == [0, 1] * 6
    # Put agent 0 of every world at the origin, heading +x, and look along the diagonals.
    env.state[:, 0, 0:3] = [0.0, 0.0, 2.0]
    env.state[:, 0, 6:10] = [1.0, 0.0, 0.0, 0.0]
    env.state[:, 1, 0:3] = [0.0, -8.0, 2.0]
    env.sensor.observe(env.state, env.next_target, env.informed, env.obs)
    n = env.sensor.params.n_rays
    toward_ne, toward_sw = n // 8, 5 * n // 8  # rays at 45 and 225 degrees
    # The block's corner at (4, 4) lies sqrt(32) = 5.657 m along the diagonal.
    for w in range(12):
        scan = env.sensor.scan[w, 0]
        near, far = (toward_ne, toward_sw) if w % 2 == 0 else (toward_sw, toward_ne)
        assert abs(scan[near] - np.sqrt(32.0)) < 0.03, (w, scan[near])
        assert scan[far] > 9.0, (w, scan[far])
    # Collisions read the same map: an agent inside its world's block collides, the same
    # point in the other map is free.
    pts = np.array([[[5.0, 5.0, 2.0], [0.0, 0.0, 2.0]]] * 12)
    d = b.obstacle_distance(np.arange(12), pts)
    assert (d[0::2, 0] < 0).all() and (d[1::2, 0] > 5).all()


def test_random_tracks_in_a_bank_keep_clear_of_their_map(two_maps):
    env = swarmkit.make_env(_bank(two_maps, "env.n_worlds=64"))
    b = env.worlds
    starts = b.starts
    d = b.obstacle_distance(np.arange(64), starts)
    assert d.min() >= 1.0 - 0.02  # world.random_track.clearance, within the grid's accuracy
    wp = b.wp_position[:, :1]
    assert b.obstacle_distance(np.arange(64), wp).min() >= 1.0 - 0.02
    assert set(b.layout.tolist()) == {0, 1}


def test_a_bank_over_its_memory_cap_is_refused_with_its_size(two_maps):
    with pytest.raises(ConfigError, match=r"2 meshes on a .* grid take 0\.0\d GB .*max_bytes"):
        swarmkit.make_env(_bank(two_maps, "env.n_worlds=2", "world.max_bytes=1000"))


def test_a_pattern_with_no_file_is_refused(tmp_path):
    with pytest.raises(ConfigError, match="matches no file"):
        swarmkit.make_env(_bank([str(tmp_path / "none*.stl")], "env.n_worlds=2"))

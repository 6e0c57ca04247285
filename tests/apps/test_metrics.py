"""Swarm metrics on hand-made trajectories."""

from __future__ import annotations

import numpy as np

from swarmkit.apps.metrics import order, pairwise_distances, track_progress


def test_order_of_aligned_opposed_and_perpendicular_swarms():
    v = np.array(
        [
            [[1, 0, 0], [2, 0, 0], [0.5, 0, 0]],  # all along +x: 1
            [[1, 0, 0], [-1, 0, 0], [1, 0, 0]],  # pairs: -1 -1 +1 (each twice) -> -1/3
            [[1, 0, 0], [0, 1, 0], [0, 0, 3]],  # perpendicular: 0
        ],
        dtype=float,
    )
    np.testing.assert_allclose(order(v), [1.0, -1.0 / 3.0, 0.0], atol=1e-12)


def test_order_ignores_agents_at_rest():
    v = np.array([[[1, 0, 0], [1, 0, 0], [0, 0, 0]]], dtype=float)
    # Pairs (0,1) and (1,0) give 1 each, the four pairs with the resting agent 0: 2/6.
    np.testing.assert_allclose(order(v), [2.0 / 6.0])


def test_pairwise_distances():
    p = np.array([[[0, 0, 0], [3, 4, 0], [0, 0, 2]]], dtype=float)
    np.testing.assert_allclose(pairwise_distances(p), [[5.0, 2.0, np.sqrt(9 + 16 + 4)]])


def test_track_progress_fraction():
    start = np.zeros(3)
    waypoints = np.array([[10.0, 0, 0], [10.0, 10.0, 0]])  # track of 20 m
    pos = np.array([[4.0, 0, 0], [10.0, 5.0, 0], [10.0, 12.0, 0], [-3.0, 0, 0]])
    passed = np.array([0, 1, 2, 0])
    np.testing.assert_allclose(track_progress(pos, passed, start, waypoints), [0.2, 0.75, 1.0, 0.0])


def test_obstacle_clearance_of_hand_placed_flights():
    import swarmkit
    from swarmkit.apps.evaluate import Episodes, summarize
    from swarmkit.core.episode import OBSTACLE, SUCCESS

    env = swarmkit.make_env(["env.n_worlds=3", "env.n_agents=2", "world.n_columns=1"])
    x, y, r = env.world.columns[0, :3]
    away = np.array([0.6, 0.8])  # the direction the flights come from
    # Each flight closes in on the column along `away` to a centre distance of r + 0.3 + c
    # (clearance c) and ends there; the third one touches it (c = -0.05). The second
    # agent follows 2 m behind.
    T = 5
    pos = np.full((T + 1, 3, 2, 3), np.nan, dtype=np.float32)
    for w, c in enumerate([0.5, 0.8, -0.05]):
        for t in range(T + 1):
            for a in range(2):
                d = r + 0.3 + c + 0.1 * (T - t) + 2.0 * a
                pos[t, w, a] = (x + d * away[0], y + d * away[1], 1.5)
    ep = Episodes(
        positions=pos,
        velocities=np.zeros_like(pos),
        length=np.array([T, T, T]),
        reason=np.array([SUCCESS, SUCCESS, OBSTACLE]),
        waypoints_passed=np.array([[1, 1], [1, 1], [0, 0]]),
        dt=0.02,
    )
    c = summarize(ep, env)["obstacle_clearance_m"]
    # The ESDF is trilinear on a 0.1 m grid: within 2 cm of the exact distance.
    assert abs(c["min"] - (-0.05)) < 0.02
    assert abs(c["successful_episodes_median"] - (0.5 + 0.8) / 2) < 0.02

    empty = swarmkit.make_env(
        ["env.n_worlds=3", "env.n_agents=2", "world=empty", "sensor=lidar"]
        + ["reward.obstacle_avoidance.variant=lidar"]
    )
    assert summarize(ep, empty)["obstacle_clearance_m"] is None


def test_a_lone_agent_has_no_inter_agent_metrics_and_valid_json():
    import json

    import swarmkit
    from swarmkit.apps.evaluate import Episodes, summarize
    from swarmkit.core.episode import SUCCESS

    env = swarmkit.make_env(["env.n_worlds=2", "env.n_agents=1", "world.n_columns=1"])
    x, y, r = env.world.columns[0, :3]
    pos = np.zeros((4, 2, 1, 3), dtype=np.float32)
    pos[..., 0], pos[..., 1], pos[..., 2] = x + r + 0.3 + 1.0, y, 1.5  # 1.0 m clear, at rest
    ep = Episodes(
        positions=pos,
        velocities=np.zeros_like(pos),
        length=np.array([3, 3]),
        reason=np.array([SUCCESS, SUCCESS]),
        waypoints_passed=np.array([[1], [1]]),
        dt=0.02,
    )
    m = summarize(ep, env)
    assert m["inter_agent_distance_m"] is None and m["order_mean"] is None
    assert abs(m["obstacle_clearance_m"]["min"] - 1.0) < 0.02
    json.dumps(m, allow_nan=False)  # strict JSON: no NaN stands in for "no pairs"

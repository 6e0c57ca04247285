"""The scripted waypoint controller flies every shipped track and proves the episode rules."""

from __future__ import annotations

import numpy as np
import pytest

import swarmkit
from swarmkit.core.episode import SUCCESS
from swarmkit.core.registry import CONTROLLERS

EMPTY = ["world=empty", "sensor=lidar", "reward.obstacle_avoidance.variant=lidar"]


def fly_first_episodes(env, controller, max_steps):
    """Run until every world has finished one episode; return each world's end reason."""
    reasons = np.zeros(env.n_worlds, dtype=np.int64)
    seen = np.zeros(env.n_worlds, dtype=bool)
    obs = env.reset()
    for _ in range(max_steps + 1):
        obs, _, _, _ = env.step(controller.act(obs))
        new = env.done_worlds[~seen[env.done_worlds]]
        reasons[new] = env.done_reasons[~seen[env.done_worlds]]
        seen[env.done_worlds] = True
        if seen.all():
            break
    assert seen.all()
    return reasons


@pytest.mark.parametrize("track", ["line", "1", "2", "3", "4"])
def test_swarm_passes_every_waypoint_in_95_of_100_episodes(track):
    env = swarmkit.make_env(
        [
            *EMPTY,
            f"world.track={track}",
            "env.n_worlds=100",
            "env.start_jitter=0.1",
            "reset=start",
            "seed=1",
        ]
    )
    controller = CONTROLLERS.build("waypoint", {}, "controller", env=env)
    reasons = fly_first_episodes(env, controller, env.params.max_steps)
    assert (reasons == SUCCESS).sum() >= 95, np.bincount(reasons, minlength=6)


def test_hovers_in_place_when_the_waypoint_is_its_own_position():
    env = swarmkit.make_env([*EMPTY, "world.track=line", "env.n_worlds=1", "env.n_agents=1"])
    # One agent aims at the waypoint's centre: no formation offset to lay into its disk.
    controller = CONTROLLERS.build(
        "waypoint", {"lead_distance": 0.0, "offset_fraction": 0.0}, "controller", env=env
    )
    start = env.state[0, 0, 0:3].copy()
    env.wp_position[:] = start  # the waypoint is where the agent already is
    action = controller.act()
    np.testing.assert_allclose(action[0], env.dynamics.hover_action(), atol=1e-6)
    flat = env.state.reshape(1, -1)
    for _ in range(500):  # 10 s of dynamics under the controller, no episode rules
        env.dynamics.step(
            flat, controller.act().astype(np.float64), env.episode_params.reshape(1, -1)
        )
    assert np.linalg.norm(env.state[0, 0, 0:3] - start) < 0.01
    assert np.linalg.norm(env.state[0, 0, 3:6]) < 0.01


def test_flying_into_a_column_ends_as_an_obstacle_collision_at_the_right_step():
    env = swarmkit.make_env(
        [
            "world.n_columns=1",
            "env.n_worlds=1",
            "env.n_agents=1",
            "reset=start",
            "env.randomize_dynamics=false",
        ]
    )
    cx, cy, radius = env.world.columns[0, :3]
    start = env.state[0, 0, 0:3].copy()
    toward = np.array([cx, cy, start[2]]) - start
    toward /= np.linalg.norm(toward)
    env.wp_position[:, 0] = np.array([cx, cy, start[2]]) + 3.0 * toward  # behind the column
    controller = CONTROLLERS.build("waypoint", {"offset_fraction": 0.0}, "controller", env=env)
    obs = env.reset()
    r = env.params.agent_radius
    for step in range(1, 2000):  # noqa: B007 (the last step is checked below)
        obs, _, dones, infos = env.step(controller.act(obs))
        if dones[0]:
            break
        x, y = env.state[0, 0, 0:2]
        assert np.hypot(x - cx, y - cy) - radius >= r - 0.005, "overlap went unreported"
    assert infos[0]["end_reason"] == "obstacle" and infos[0]["collided"] == "obstacle"
    assert infos[0]["episode"]["l"] == step
    # At the reported step the sphere touches the column (full-state observations start
    # with the position), while at every earlier step it was clear (checked above), both
    # within the ESDF's interpolation error of a few mm at 0.1 m spacing.
    x, y = infos[0]["terminal_observation"][0:2].astype(np.float64)
    assert np.hypot(x - cx, y - cy) - radius < r + 0.005

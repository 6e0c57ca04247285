"""Both classical controllers fly on every kind of world, with either sensor, and
through every waypoint of an empty track, with an uninformed agent too."""

from __future__ import annotations

import numpy as np
import pytest

import swarmkit
from swarmkit.core.episode import SUCCESS
from swarmkit.core.evaluate import rollout
from swarmkit.core.registry import CONTROLLERS

LIDAR = ["sensor=lidar", "reward.obstacle_avoidance.variant=lidar"]
WORLDS_AND_SENSORS = {
    "full_state-columns": ["sensor=full_state"],  # columns from the observation, no LiDAR
    "lidar-columns": LIDAR,
    "lidar-forest": ["world=forest", *LIDAR],
    "lidar-mesh": "mesh",
}


@pytest.mark.parametrize("name", ["boids", "pacnav"])
@pytest.mark.parametrize("case", list(WORLDS_AND_SENSORS), ids=list(WORLDS_AND_SENSORS))
def test_runs_on_every_world_and_sensor(name, case, mesh_world_overrides):
    overrides = WORLDS_AND_SENSORS[case]
    if overrides == "mesh":
        overrides = [*mesh_world_overrides, *LIDAR]
    env = swarmkit.make_env([*overrides, "env.n_worlds=2", "env.n_agents=3"])
    controller = CONTROLLERS.build(name, {}, "controller", env=env)
    obs = env.reset()
    start = env.positions.copy()
    for _ in range(100):
        action = controller.act(obs)
        assert action.shape == (6, env.dynamics.action_dim)
        assert np.isfinite(action).all() and np.abs(action).max() <= 1.0
        obs, _, _, _ = env.step(action)
    assert np.isfinite(env.state).all()
    assert np.linalg.norm(env.positions - start, axis=-1).max() > 0.5  # it flies


@pytest.mark.parametrize("name", ["boids", "pacnav"])
@pytest.mark.parametrize("track", ["line", "2"])
@pytest.mark.parametrize(
    "swarm", [[], ["env.n_agents=3", "env.uninformed=[2]"]], ids=["informed", "uninformed"]
)
def test_every_one_of_20_seeded_episodes_on_an_empty_track_succeeds(name, track, swarm):
    # Uninformed: agent 2 sees no waypoint and follows the others through every one.
    env = swarmkit.make_env(
        ["world=empty", *LIDAR, f"world.track={track}", "env.n_worlds=20"]
        + ["env.start_jitter=0.1", "reset=start", "seed=1", *swarm]
    )
    ep = rollout(env, CONTROLLERS.build(name, {}, "controller", env=env).act)
    assert (ep.reason == SUCCESS).all(), np.bincount(ep.reason, minlength=6)


def test_both_lidar_forms_give_the_same_obstacles():
    # With sector_obs=point the observation carries the closest points themselves; the
    # controllers must perceive what the range form plus the sensor's points give them.
    from swarmkit.controllers._geometry import Onboard

    seen = {}
    for form in ("range", "point"):
        env = swarmkit.make_env([*LIDAR, f"sensor.sector_obs={form}", "env.n_worlds=3"])
        perception = Onboard(env, column_radius=0.2).perceive(env.reset())
        seen[form] = perception.obstacles, perception.obstacle_valid
    (points_r, valid_r), (points_p, valid_p) = seen["range"], seen["point"]
    assert valid_r.shape == (3, 4, 6) and 0 < valid_r.sum() < valid_r.size
    np.testing.assert_array_equal(valid_p, valid_r)
    np.testing.assert_allclose(points_p[valid_r], points_r[valid_r], atol=1e-5)

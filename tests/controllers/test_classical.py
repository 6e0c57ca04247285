"""The scripted swarm controllers fly on every kind of world, with either sensor, and
through every waypoint of an empty track, with an uninformed agent too."""

from __future__ import annotations

import numpy as np
import pytest

import swarmkit
from swarmkit.apps.evaluate import rollout
from swarmkit.core.episode import SUCCESS
from swarmkit.core.registry import CONTROLLERS

LIDAR = ["sensor=lidar", "reward.obstacle_avoidance.variant=lidar"]
WORLDS_AND_SENSORS = {
    "full_state-columns": ["sensor=full_state"],  # columns from the observation, no LiDAR
    "lidar-columns": LIDAR,
    "lidar-forest": ["world=forest", *LIDAR],
    "lidar-mesh": "mesh",
}


@pytest.mark.parametrize("name", ["boids", "pacnav", "planner"])
@pytest.mark.parametrize("case", list(WORLDS_AND_SENSORS), ids=list(WORLDS_AND_SENSORS))
def test_runs_on_every_world_and_sensor(name, case, mesh_world_overrides):
    overrides = WORLDS_AND_SENSORS[case]
    if overrides == "mesh":
        overrides = [*mesh_world_overrides, *LIDAR]
    env = swarmkit.make_env([*overrides, "env.n_worlds=2", "env.n_agents=3"])
    controller = CONTROLLERS.build(name, {}, "controller", env=env)
    obs = env.reset()
    first = env.worlds.wp_position[:, 0][:, None, :]  # (worlds, 1, 3)
    before = np.linalg.norm(env.positions - first, axis=-1)
    for _ in range(100):
        action = controller.act(obs)
        assert action.shape == (6, env.dynamics.action_dim)
        assert np.isfinite(action).all() and np.abs(action).max() <= 1.0
        obs, _, dones, _ = env.step(action)
        assert not dones.any()  # nobody collides or leaves in the first 2 s
    assert np.isfinite(env.state).all()
    # In 2 s every agent closes on the first waypoint by more than 1 m (1.2 to 1.7 m
    # measured for both controllers on columns and forest).
    after = np.linalg.norm(env.positions - first, axis=-1)
    assert (before - after).min() > 1.0, before - after


@pytest.mark.parametrize("name", ["boids", "pacnav", "planner"])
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


def _cohesion(name: str, overrides: list[str]) -> tuple[np.ndarray, np.ndarray]:
    """Boids' cohesion term at the start of an episode, and the agents' positions."""
    env = swarmkit.make_env(["world=empty", *LIDAR, "env.n_worlds=1", "reset=start", *overrides])
    controller = CONTROLLERS.build(name, {}, "controller", env=env)
    rules = controller.rules(env.reset())
    return rules["cohesion"][0], env.positions[0].copy()


def test_the_k_nearest_neighbours_of_the_observation_are_the_swarm_a_rule_sees():
    # Six agents seeing their two nearest: cohesion (1.5 1/s^2, eq. 4.12) pulls each toward
    # the mean of those two only.
    pull, p = _cohesion("boids", ["env.n_agents=6", "sensor.n_neighbours=2"])
    for i in range(6):
        rel = np.delete(p - p[i], i, axis=0)
        # Squared distances summed as the sensor sums them: equal ones go by index.
        nearest = rel[np.argsort((rel**2).sum(axis=1), kind="stable")[:2]]
        np.testing.assert_allclose(pull[i], 1.5 * nearest.mean(axis=0), atol=1e-5)
    # Three agents and five slots: the two slots past the others hold the sensor's far
    # stand-in (50 m ahead), which no rule may take for an agent.
    pull, p = _cohesion("boids", ["env.n_agents=3", "sensor.n_neighbours=5"])
    for i in range(3):
        np.testing.assert_allclose(pull[i], 1.5 * (p.sum(axis=0) - 3 * p[i]) / 2, atol=1e-5)


@pytest.mark.parametrize("name", ["boids", "pacnav"])
@pytest.mark.parametrize("k", [1, 6])
def test_controllers_fly_with_fewer_or_more_neighbour_slots_than_others(name, k):
    from swarmkit.controllers._geometry import Onboard

    env = swarmkit.make_env(
        [*LIDAR, "env.n_worlds=2", "env.n_agents=4", f"sensor.n_neighbours={k}"]
    )
    controller = CONTROLLERS.build(name, {}, "controller", env=env)
    assert Onboard(env, 0.2).perceive(env.reset()).neighbours.shape == (2, 4, min(k, 3), 3)
    obs = env.reset()
    start = env.positions.copy()
    for _ in range(60):
        obs, _, _, _ = env.step(controller.act(obs))
    assert np.isfinite(env.state).all()
    assert np.linalg.norm(env.positions - start, axis=-1).max() > 0.3


@pytest.mark.parametrize("name", ["boids", "pacnav", "planner"])
def test_eval_flies_a_controller_through_worlds_of_their_own(name, tmp_path):
    import json

    from tests.cli import swarmkit as cli

    out = cli(
        "eval", f"controller={name}", *LIDAR, "world.layouts=per_world", "world.track=random",
        "world.n_columns=[20,40]", "sensor.n_neighbours=2", "episodes=4", "env.max_steps=150",
        "world.layout_seed=1000000000", cwd=tmp_path,
    )  # fmt: skip
    assert out.returncode == 0, out.stderr[-3000:]
    assert f"controller {name} on random_columns, a layout per world, random tracks" in out.stdout
    report = json.loads(next(tmp_path.glob("runs/eval/*/eval.json")).read_text())
    assert report["n_episodes"] == 4 and report["layouts"] == "per_world"
    # Held-out layouts: episode e flies seed 10^9 + e, its layout and its track.
    seeds = [e["layout_seed"] for e in report["episodes"]]
    assert seeds == [1_000_000_000 + e for e in range(4)]
    assert [e["track_seed"] for e in report["episodes"]] == seeds
    assert all(e["track"]["length_m"] >= 4.0 for e in report["episodes"])

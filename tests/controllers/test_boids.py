"""The boids controller: each rule on hand-made observations, then whole flights.

Hand-made observations are written through the LiDAR sensor's layout, so a rule sees only
what a policy would; the expected accelerations follow from the default parameters of
conf/controller/boids.yaml by hand.
"""

from __future__ import annotations

import numpy as np
import pytest

import swarmkit
from swarmkit.core.errors import ConfigError
from swarmkit.core.registry import CONTROLLERS
from tests.controllers.common import observation

EMPTY = ["world=empty", "sensor=lidar", "reward.obstacle_avoidance.variant=lidar"]


def hand_made_env(n_agents: int):
    env = swarmkit.make_env([*EMPTY, "env.n_worlds=1", f"env.n_agents={n_agents}"])
    return env, CONTROLLERS.build("boids", {}, "controller", env=env)


def test_separation_pushes_two_agents_half_a_metre_apart_along_their_line():
    env, boids = hand_made_env(2)
    rules = boids.rules(observation(env, [[0, 0, 1.5], [0.5, 0, 1.5]]))
    # eq. 4.11 ramp: 6 m/s^2 * (1.5 - 0.5) / (1.5 - 0.6) = 6.667 m/s^2, away from the other.
    np.testing.assert_allclose(rules["separation"][0, 0], [-6.667, 0, 0], atol=1e-3)
    np.testing.assert_allclose(rules["separation"][0, 1], [6.667, 0, 0], atol=1e-3)
    # No neighbour within 1.5 m: no push at all.
    rules = boids.rules(observation(env, [[0, 0, 1.5], [2.0, 0, 1.5]]))
    np.testing.assert_allclose(rules["separation"], 0.0)


def test_separation_from_an_agent_overhead_is_mostly_sideways():
    env, boids = hand_made_env(2)
    # 0.3 m to the side and 1 m above: eq. 4.11's distance sqrt(0.09 + 1/4) = 0.583 m.
    rules = boids.rules(observation(env, [[0, 0, 1.5], [0, 0.3, 2.5]]))
    push = rules["separation"][0, 0]
    assert push[1] < 0 and abs(push[2]) < abs(push[1])  # sideways more than down


def test_cohesion_pulls_toward_the_centre_of_the_others():
    env, boids = hand_made_env(3)
    rules = boids.rules(observation(env, [[0, 0, 1.5], [3, 0, 1.5], [3, 2, 1.5]]))
    # eq. 4.12: 1.5 / s^2 * centre (3, 1, 0) m.
    np.testing.assert_allclose(rules["cohesion"][0, 0], [4.5, 1.5, 0.0], atol=1e-6)


def test_alignment_matches_the_velocity_estimated_from_a_neighbour_moving_at_1_m_s():
    env, boids = hand_made_env(2)
    dt = env.params.dt
    for step in range(50):  # 1 s, five time constants of the velocity estimate
        y = 1.0 * dt * step
        obs = observation(env, [[0, 0, 1.5], [2, y, 1.5]], velocities=[[0, 0, 0], [0, 1, 0]])
        rules = boids.rules(obs)
        env.steps[:] = step + 1  # the episode goes on: keep the tracks
    # eq. 4.13: 3 / s * (estimated 0.9^50-converged 1 m/s in y - own 0); 1 - 0.9^50 = 0.995.
    np.testing.assert_allclose(rules["alignment"][0, 0], [0.0, 2.985, 0.0], atol=0.01)


def test_an_obstacle_1_m_ahead_in_sector_0_pushes_straight_back():
    env, boids = hand_made_env(2)
    rules = boids.rules(observation(env, [[0, 0, 1.5], [-5, 0, 1.5]], sector0=1.0))
    # Surface gap 1 - 0.3 = 0.7 m: 1 m^2/s^2 * (1/0.7 - 1/1.5) = 0.762 m/s^2 backwards;
    # at rest there is no heading to steer from.
    np.testing.assert_allclose(rules["obstacles"][0, 0], [-0.762, 0, 0], atol=1e-3)
    np.testing.assert_allclose(rules["obstacles"][0, 1], 0.0)  # agent 1 sees nothing


def test_an_agent_flying_at_an_obstacle_also_steers_around_it():
    env, boids = hand_made_env(2)
    obs = observation(
        env, [[0, 0, 1.5], [-5, 0, 1.5]], velocities=[[1, 0.1, 0], [0, 0, 0]], sector0=1.0
    )
    push = boids.rules(obs)["obstacles"][0, 0]
    # The radial 0.762 m/s^2 back, plus 2 m^2/s^2 * 0.762 / m * cos(5.7 deg) = 1.516 m/s^2
    # sideways, to the side (+y) the velocity already leans to.
    np.testing.assert_allclose(push, [-0.762, 1.516, 0], atol=1e-3)


def test_informed_agents_head_for_the_waypoint_at_cruise_speed():
    env, boids = hand_made_env(2)
    obs = observation(env, [[0, 0, 1.5], [-5, 0, 1.5]], waypoints=[[5, 0, 0], [0, 0, 0]])
    rules = boids.rules(obs)
    # 2 / s * (1.2 m/s toward the aim point 5 + 2 m ahead - rest).
    np.testing.assert_allclose(rules["goal"][0, 0], [2.4, 0, 0], atol=1e-6)
    np.testing.assert_allclose(rules["goal"][0, 1], 0.0)  # uninformed: no goal term


def test_an_uninformed_agent_accelerates_toward_its_informed_neighbours():
    env, boids = hand_made_env(3)
    obs = observation(
        env, [[0, 0, 1.5], [3, 0, 1.5], [3, 1.5, 1.5]], waypoints=[[0, 0, 0], [5, 0, 0], [5, 0, 0]]
    )
    total = sum(boids.rules(obs).values())[0, 0]
    assert total[0] > 3.0  # cohesion 1.5 / s^2 * 3 m toward them


LIDAR = ["sensor=lidar", "reward.obstacle_avoidance.variant=lidar"]


@pytest.mark.parametrize("name", ["boids", "pacnav"])
def test_heading_frame_observations_are_refused_in_one_line(name):
    # The swarm controllers take their yaw from the rotation block, which the heading
    # frame turns to zero: they would steer in the wrong frame.
    env = swarmkit.make_env([*EMPTY, "env.n_worlds=1", "env.n_agents=2", "sensor.frame=heading"])
    with pytest.raises(ConfigError, match=r"sensor\.frame=heading.*use sensor\.frame=world"):
        CONTROLLERS.build(name, {}, "controller", env=env)


def test_a_bad_parameter_is_refused_at_construction_with_its_name():
    env, _ = hand_made_env(2)
    with pytest.raises(ConfigError, match="controller.contact_distance=2.0"):
        CONTROLLERS.build("boids", {"contact_distance": 2.0}, "controller", env=env)

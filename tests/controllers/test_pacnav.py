"""The PACNav controller: its path metrics, threat rule and target choice, then flights.

Hand-made observations are written through the LiDAR sensor's layout; the expected
numbers follow from the defaults of conf/controller/pacnav.yaml by hand (safety radius
0.6 m, R_0 = 2.5 m so threats act within a gap of d_max = 1.9 m, R_f = 4 m).
"""

from __future__ import annotations

import math

import numpy as np
import pytest

import swarmkit
from swarmkit.controllers.pacnav import NO_TARGET, _threat, path_persistence, path_similarity
from swarmkit.core.errors import ConfigError
from swarmkit.core.registry import CONTROLLERS
from tests.controllers.common import observation

EMPTY = ["world=empty", "sensor=lidar", "reward.obstacle_avoidance.variant=lidar"]
LIDAR = ["sensor=lidar", "reward.obstacle_avoidance.variant=lidar"]


def hand_made_env(n_agents: int):
    env = swarmkit.make_env([*EMPTY, "env.n_worlds=1", f"env.n_agents={n_agents}"])
    return env, CONTROLLERS.build("pacnav", {}, "controller", env=env)


# -- path persistence and similarity ------------------------------------------------------

STRAIGHT = np.array([[k, 0.0, 0.0] for k in range(6)])
ZIGZAG = np.array([[0, 0, 0], [1, 0, 0], [1, 1, 0], [2, 1, 0], [2, 2, 0], [3, 2, 0]], float)
BACK_AND_FORTH = np.array([[k % 2, 0.0, 0.0] for k in range(6)])


def test_path_persistence_is_1_straight_0_for_right_angle_turns_minus_1_for_reversals():
    assert path_persistence(STRAIGHT, 6, 0.01) == pytest.approx(1.0)
    assert path_persistence(ZIGZAG, 6, 0.01) == pytest.approx(0.0)
    assert path_persistence(BACK_AND_FORTH, 6, 0.01) == pytest.approx(-1.0)
    assert path_persistence(STRAIGHT, 2, 0.01) == -1.0  # too short to say
    assert path_persistence(np.zeros((6, 3)), 6, 0.01) == 0.0  # hovering: no direction


def test_path_similarity_compares_simultaneous_displacements():
    beside = STRAIGHT + [0.0, 3.0, 0.0]
    across = np.array([[0.0, k, 0.0] for k in range(6)])
    assert path_similarity(STRAIGHT, beside, 6, 0.01) == pytest.approx(1.0)
    assert path_similarity(STRAIGHT, across, 6, 0.01) == pytest.approx(0.0)
    assert path_similarity(STRAIGHT, STRAIGHT[::-1].copy(), 6, 0.01) == pytest.approx(-1.0)


# -- the threat rule ------------------------------------------------------------------------


def test_a_threat_straight_ahead_pushes_straight_back_at_rest():
    # Gap 1 - 0.6 = 0.4 m: 1 m^1.5/s * (1/sqrt(0.4) - 1/sqrt(1.9)) = 0.8556 m/s.
    fx, fy = _threat(1.0, 0.0, 0.6, 1.9, 1.0, 0.0, 0.0)
    assert (fx, fy) == pytest.approx((-0.8556, 0.0), abs=1e-4)


def test_a_threat_turns_the_push_toward_the_agents_motion_by_90_deg_times_gap_over_d_max():
    fx, fy = _threat(1.0, 0.0, 0.6, 1.9, 1.0, 0.0, 1.0)  # moving left (+y)
    turn = 0.5 * math.pi * 0.4 / 1.9  # 0.331 rad off straight back, toward +y
    assert math.hypot(fx, fy) == pytest.approx(0.8556, abs=1e-4)
    assert math.atan2(fy, -fx) == pytest.approx(turn, abs=1e-9)
    # At the rim of R_0 the push would be purely sideways, and it vanishes there.
    assert _threat(2.5, 0.0, 0.6, 1.9, 1.0, 0.0, 1.0) == (0.0, 0.0)


def test_an_obstacle_1_m_ahead_in_sector_0_makes_a_holding_agent_back_off():
    env, pacnav = hand_made_env(2)
    # Agent 0 is uninformed and has no target yet (the other is 8 m behind, with no path
    # history): its desired velocity is the threat rule's alone.
    v = pacnav.plan(observation(env, [[0, 0, 1.5], [-8, 0, 1.5]], sector0=1.0))
    np.testing.assert_allclose(v[0, 0], [-0.8556, 0, 0], atol=1e-4)
    assert pacnav.target[0, 0] == NO_TARGET
    v = pacnav.plan(observation(env, [[0, 0, 1.5], [-8, 0, 1.5]], sector0=3.0))
    np.testing.assert_allclose(v[0, 0], 0.0)  # 3 m is beyond R_0: no threat


def test_informed_agents_fly_to_the_waypoint_at_max_speed():
    env, pacnav = hand_made_env(2)
    obs = observation(env, [[0, 0, 1.5], [-8, 0, 1.5]], waypoints=[[10, 0, 0], [0, 0, 0]])
    v = pacnav.plan(obs)
    # k_nav * 16 m (10 + lead 6) capped at 1 m/s, slowed by the group factor
    # 1 - ((8 - 0.6) / 10)^2 = 0.4524 for the neighbour 8 m away: 1.2 * 16 * 0.4524 > 1.
    np.testing.assert_allclose(v[0, 0], [1.0, 0, 0], atol=1e-9)


# -- target choice ----------------------------------------------------------------------------


def fly_hand_made(env, pacnav, paths, steps=150):
    """Agent 0 hovers at the origin while the others are at ``paths(step) -> (A - 1, 3)``."""
    for step in range(steps):
        pacnav.plan(observation(env, np.vstack([[0.0, 0.0, 1.5], paths(step)])))
        env.steps[:] = step + 1  # the episode goes on: keep the paths


def chosen(pacnav, position):
    """Whether agent 0's target is the neighbour now at ``position``."""
    k = pacnav.target[0, 0]
    return k >= 0 and np.allclose(pacnav.tracks.relative[0, 0, k], position - [0, 0, 1.5])


# Paths are recorded every 0.2 s, i.e. every 10 steps of 0.02 s.
def steady(step):  # 6 m out, flying straight on at 1 m/s
    return np.array([6.0 + 0.02 * step, 0.0, 1.5])


def erratic(step):  # 6 m out the other side, jumping back and forth between recordings
    return np.array([0.5 * ((step // 10) % 2), -6.0, 1.5])


def test_an_uninformed_agent_chooses_the_steady_neighbour_over_the_erratic_one():
    env, pacnav = hand_made_env(3)
    fly_hand_made(env, pacnav, lambda s: np.stack([steady(s), erratic(s)]))
    assert chosen(pacnav, steady(149))
    # 15 recorded points, 14 displacements. Steady: persistence 1, similarity 0 to the
    # other (7 alike, 7 opposite); erratic: persistence -1 (every turn a reversal), 0.
    k = pacnav.target[0, 0]
    assert pacnav.score[0, 0, k] == pytest.approx(1.0, abs=1e-6)
    assert pacnav.score[0, 0, 1 - k] == pytest.approx(-1.0, abs=1e-6)


def test_only_neighbours_farther_than_r_f_can_be_chosen():
    def inside(step):  # steady, but 3 to 3.3 m away: inside R_f = 4 m
        return np.array([3.0 + 0.002 * step, 0.0, 1.5])

    env, pacnav = hand_made_env(3)
    fly_hand_made(env, pacnav, lambda s: np.stack([inside(s), erratic(s)]))
    assert chosen(pacnav, erratic(149))  # the only candidate, however erratic
    env, pacnav = hand_made_env(3)
    fly_hand_made(env, pacnav, lambda s: np.stack([inside(s), [0.0, 3.5, 1.5]]))
    assert pacnav.target[0, 0] == NO_TARGET  # nobody to follow: hold in place
    np.testing.assert_allclose(pacnav.desired_velocity[0, 0], 0.0)


def test_an_uninformed_agent_moves_toward_the_informed_neighbour_it_follows():
    env, pacnav = hand_made_env(3)
    fly_hand_made(env, pacnav, lambda s: np.stack([steady(s), erratic(s)]))
    # Along its target's recorded path, which lies straight ahead (+x), at the 1 m/s cap.
    np.testing.assert_allclose(pacnav.desired_velocity[0, 0], [1.0, 0.0, 0.0], atol=1e-6)


# -- flights ------------------------------------------------------------------------------------


def test_a_bad_parameter_is_refused_at_construction_with_its_name():
    env, _ = hand_made_env(2)
    with pytest.raises(ConfigError, match="controller.threat_radius=0.5"):
        CONTROLLERS.build("pacnav", {"threat_radius": 0.5}, "controller", env=env)
    with pytest.raises(ConfigError, match="controller.history_interval=0.001"):
        CONTROLLERS.build("pacnav", {"history_interval": 0.001}, "controller", env=env)

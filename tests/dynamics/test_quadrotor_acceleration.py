"""The quadrotor flown by acceleration commands: its onboard geometric layer and flights."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import yaml

from swarmkit.core.errors import ConfigError
from swarmkit.core.registry import DYNAMICS, make_params
from swarmkit.dynamics.quadrotor import QuadrotorAccelerationParams

CONF = Path(__file__).resolve().parents[2] / "conf" / "dynamics" / "quadrotor_acceleration.yaml"


def build(**params):
    return DYNAMICS.build("quadrotor_acceleration", params, "dynamics", dt=0.02)


def test_the_onboard_layer_is_the_body_rate_quadrotors_geometric_layer():
    # 1000 random attitudes and commands: thrust, roll and pitch rates equal what the
    # scripted controllers' layer gives for acceleration a[0:3] * 5 m/s^2 at the current
    # heading, to rounding; the yaw rate command passes through.
    quad = build()
    body_rate = DYNAMICS.build("quadrotor", {}, "dynamics", dt=0.02)
    rng = np.random.default_rng(0)
    state = np.zeros((1000, 23))
    q = rng.normal(size=(1000, 4))
    q[:, 0] += 2.0  # mostly upright, some far from it
    state[:, 6:10] = q / np.linalg.norm(q, axis=1, keepdims=True)
    command = rng.uniform(-1.0, 1.0, (1000, 4))
    w, x, y, z = state[:, 6:10].T
    yaw = np.arctan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z))
    mine = quad.body_rate_action(state, command)
    expected = body_rate.acceleration_to_action(state, 5.0 * command[:, :3], yaw)
    np.testing.assert_allclose(mine[:, :3], expected[:, :3], rtol=0, atol=1e-12)
    np.testing.assert_array_equal(mine[:, 3], command[:, 3])


def test_zero_command_hovers():
    quad = build()
    start = np.array([[0.0, 0.0, 1.0], [3.0, -2.0, 2.0]])
    s = quad.initial_state(start, np.array([0.0, 2.0]))
    ep = quad.default_episode_params(2)
    for _ in range(500):  # 10 s
        quad.step(s, np.tile(quad.hover_action(), (2, 1)), ep)
    assert np.linalg.norm(s[:, 0:3] - start, axis=1).max() < 1e-3


def test_a_forward_command_accelerates_at_its_value_after_the_tilt_lag():
    # 2 m/s^2 along x (a[0] = 0.4) for 2 s without drag: the body tilts to atan(2 / g) =
    # 11.5 deg within a few tenths of a second (attitude gain 8 /s, motor lag 33 ms), then
    # accelerates at 2 m/s^2; so 2 * (2 - lag) m/s with a lag of 0.1 to 0.25 s, the
    # height held within 5 cm and no sideways drift.
    quad = build(drag=[0.0, 0.0, 0.0])
    s = quad.initial_state(np.array([[0.0, 0.0, 1.5]]), np.array([0.0]))
    ep = quad.default_episode_params(1)
    for _ in range(100):
        quad.step(s, np.array([[0.4, 0.0, 0.0, 0.0]]), ep)
    vx, vy = s[0, 3], s[0, 4]
    assert 3.5 < vx < 3.8, vx
    assert abs(vy) < 1e-6
    assert abs(s[0, 2] - 1.5) < 0.05


def test_acceleration_to_action_scales_and_turns_heading_error_into_yaw_rate():
    quad = build()
    s = quad.initial_state(np.zeros((1, 3)), np.array([0.2]))
    action = quad.acceleration_to_action(s, np.array([[1.0, -2.0, 0.5]]), np.array([0.5]))
    # a / 5 m/s^2; yaw rate 8 /s * 0.3 rad over 3 rad/s at +-1.
    np.testing.assert_allclose(action, [[0.2, -0.4, 0.1, 0.8]], atol=1e-12)
    # Heading errors wrap: from +3.0 to -3.0 rad is +0.283 rad the short way.
    s = quad.initial_state(np.zeros((1, 3)), np.array([3.0]))
    action = quad.acceleration_to_action(s, np.zeros((1, 3)), np.array([-3.0]))
    assert action[0, 3] == pytest.approx(8.0 * (2 * np.pi - 6.0) / 3.0, abs=1e-9)


def test_heading_frame_commands_are_turned_with_the_yaw():
    # At yaw 90 deg, "forward" (1, 0) in the heading frame is world +y: the body-rate
    # action equals the world-frame layer's for (0, 1); and acceleration_to_action gives
    # back the heading-frame command for a world acceleration, for 1000 random attitudes.
    heading, world = build(frame="heading"), build()
    s = heading.initial_state(np.zeros((1, 3)), np.array([np.pi / 2]))
    np.testing.assert_allclose(
        heading.body_rate_action(s, np.array([[0.4, 0.0, 0.1, 0.0]])),
        world.body_rate_action(s, np.array([[0.0, 0.4, 0.1, 0.0]])),
        atol=1e-12,
    )
    action = heading.acceleration_to_action(s, np.array([[0.0, 2.0, 0.5]]), np.array([np.pi / 2]))
    np.testing.assert_allclose(action, [[0.4, 0.0, 0.1, 0.0]], atol=1e-12)
    rng = np.random.default_rng(1)
    state = np.zeros((1000, 23))
    q = rng.normal(size=(1000, 4))
    q[:, 0] += 2.0
    state[:, 6:10] = q / np.linalg.norm(q, axis=1, keepdims=True)
    acc = rng.uniform(-3.0, 3.0, (1000, 3))
    yaw = rng.uniform(-np.pi, np.pi, 1000)
    np.testing.assert_allclose(
        heading.body_rate_action(state, heading.acceleration_to_action(state, acc, yaw))[:, :3],
        world.body_rate_action(state, world.acceleration_to_action(state, acc, yaw))[:, :3],
        atol=1e-9,
    )
    with pytest.raises(ConfigError, match=r"dynamics\.frame='body'"):
        build(frame="body")


def test_a_bad_acceleration_range_is_refused():
    with pytest.raises(ConfigError, match=r"dynamics\.acceleration_max=0"):
        build(acceleration_max=0)


def test_yaml_lists_its_own_param_over_the_quadrotors():
    values = yaml.safe_load(CONF.read_text())
    assert values.pop("defaults") == ["quadrotor", "_self_"]
    assert values.pop("name") == "quadrotor_acceleration"
    assert make_params(QuadrotorAccelerationParams, values, "dynamics") == (
        QuadrotorAccelerationParams()
    )


def test_an_exported_policy_names_its_commands():
    from swarmkit.apps.export import action_semantics

    meaning = action_semantics(build(acceleration_max=4.0))
    assert [c["name"] for c in meaning["components"]] == [
        "acceleration_x", "acceleration_y", "acceleration_z", "body_rate_z",
    ]  # fmt: skip
    assert [c["scale"] for c in meaning["components"]] == [4.0, 4.0, 4.0, 3.0]

"""The others in an observation: their positions and, on request, their velocities,
relative to the observing agent, nearest first, in both built-in sensors."""

from __future__ import annotations

import numpy as np
import pytest

import swarmkit

SENSORS = {
    "lidar": ["sensor=lidar", "reward.obstacle_avoidance.variant=lidar"],
    "full_state": ["sensor=full_state"],
}


def _observe(sensor: str, velocities: bool) -> tuple[np.ndarray, dict[str, slice]]:
    env = swarmkit.make_env(
        [*SENSORS[sensor], "env.n_worlds=1", "env.n_agents=3", "sensor.n_neighbours=3"]
        + [f"sensor.neighbour_velocity={str(velocities).lower()}"]
    )
    env.reset()
    state = env.state.copy()
    # Agent 0 at the origin of its frame; agent 2 is 1 m away, agent 1 2 m away.
    state[0, :, 0:3] = [[5.0, 0.0, 1.5], [5.0, 2.0, 1.5], [6.0, 0.0, 1.5]]
    state[0, :, 3:6] = [[1.0, 0.0, 0.0], [0.0, 2.0, 0.0], [0.0, 0.0, -1.0]]
    out = np.zeros((1, 3, env.sensor.obs_dim), dtype=np.float32)
    waypoint = np.zeros((1, 3, 3))
    env.sensor.observe(state, waypoint, np.ones((1, 3), dtype=bool), out)
    blocks, start = {}, 0
    for c in env.sensor.components:
        blocks[c.name] = slice(start, start + c.size)
        start += c.size
    assert start == env.sensor.obs_dim
    return out[0, 0], blocks


@pytest.mark.parametrize("sensor", sorted(SENSORS))
def test_neighbour_velocities_follow_the_positions_in_the_same_order(sensor):
    obs, blocks = _observe(sensor, True)
    # Nearest first: agent 2 (1 m), agent 1 (2 m), then the pad slot of a missing third.
    assert np.allclose(obs[blocks["neighbours"]][:6], [1, 0, 0, 0, 2, 0])
    # v_2 - v_0 = (-1, 0, -1), v_1 - v_0 = (-1, 2, 0), and zero for the padded slot.
    assert np.allclose(obs[blocks["neighbour_velocities"]], [-1, 0, -1, -1, 2, 0, 0, 0, 0])


@pytest.mark.parametrize("sensor", sorted(SENSORS))
def test_without_neighbour_velocities_the_observation_is_as_before(sensor):
    plain, plain_blocks = _observe(sensor, False)
    full, blocks = _observe(sensor, True)
    assert "neighbour_velocities" not in plain_blocks
    assert len(full) == len(plain) + 9
    kept = np.delete(full, np.arange(len(full))[blocks["neighbour_velocities"]])
    assert np.array_equal(kept, plain)

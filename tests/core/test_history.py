"""A memory of recent observations (``env.obs_frames``): which frames the policy sees, at
an episode's start and end, and what is refused."""

from __future__ import annotations

import numpy as np
import pytest

from swarmkit.core.config import compose
from swarmkit.core.errors import ConfigError
from swarmkit.core.simulation import Simulation

EMPTY = [
    "world=empty",
    "world.track=line",
    "sensor=lidar",
    "reward.obstacle_avoidance.variant=lidar",
    "env.n_worlds=3",
    "env.n_agents=2",
    "env.max_steps=9",  # every world times out after 9 steps, all at once
    "env.start_jitter=0.05",
    "seed=4",
]


def test_the_policy_sees_its_last_frames_newest_first_from_the_episodes_start():
    """Three frames two steps apart, beside the same env with one frame: at every step
    the stacked frames are the single-frame observations of this step, 2 and 4 steps
    ago, never reaching back past the episode's first observation; the terminal
    observation is stacked the same way."""
    one = Simulation(compose(EMPTY))
    three = Simulation(compose([*EMPTY, "env.obs_frames=3", "env.obs_frame_every=2"]))
    D = one.observation_space.shape[0]
    assert three.observation_space.shape == (3 * D,)
    rng = np.random.default_rng(0)
    past = [one.reset(1)]  # the single-frame observations of this episode, (W*A, D) each
    got = three.reset(1)
    np.testing.assert_array_equal(got, np.tile(past[0], 3))  # no past yet: all the first
    hover = np.tile(one.dynamics.hover_action(), (one.num_agents, 1))
    ends = 0
    for _ in range(25):
        act = hover + rng.uniform(-0.1, 0.1, hover.shape)
        obs1, rew1, done1 = one.step_arrays(act)
        obs3, rew3, done3 = three.step_arrays(act)
        np.testing.assert_array_equal(rew1, rew3)
        np.testing.assert_array_equal(done1, done3)
        if done1.any():
            ends += 1
            last = one.terminal_obs.reshape(-1, D)
            s = len(past)  # 9 steps flown: the terminal frame and those 2 and 4 before
            want = np.concatenate([last, past[s - 2], past[s - 4]], axis=1)
            np.testing.assert_array_equal(three.terminal_obs.reshape(-1, 3 * D), want)
            past = [obs1.copy()]
            np.testing.assert_array_equal(obs3, np.tile(obs1, 3))
            continue
        past.append(obs1.copy())
        s = len(past) - 1  # steps into the episode
        want = np.concatenate([past[s], past[max(s - 2, 0)], past[max(s - 4, 0)]], axis=1)
        np.testing.assert_array_equal(obs3, want)
    assert ends == 2  # steps 9 and 18


def test_one_frame_is_the_sensors_observation_itself():
    sim = Simulation(compose(EMPTY))
    assert sim.history is None and sim.policy_obs is sim.obs
    assert sim.observation_space.shape == (sim.sensor.obs_dim,)


@pytest.mark.parametrize(
    ("override", "message"),
    [
        ("env.obs_frames=0", "env.obs_frames=0: must be at least 1"),
        ("env.obs_frame_every=0", "env.obs_frame_every=0: must be at least 1"),
    ],
)
def test_no_frames_or_no_steps_between_them_is_refused(override, message):
    with pytest.raises(ConfigError) as err:
        Simulation(compose([*EMPTY, override]))
    assert message in str(err.value)

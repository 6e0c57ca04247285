"""Gymnasium and PettingZoo adapters, checked with those libraries' own tools."""

from __future__ import annotations

import numpy as np
from gymnasium.utils.performance import benchmark_vector_step
from gymnasium.vector import AutoresetMode
from gymnasium.wrappers.vector import RecordEpisodeStatistics
from pettingzoo.test import parallel_api_test, parallel_seed_test

from swarmkit.core.adapters import GymVectorEnv, ParallelSwarmEnv

EMPTY = [
    "world=empty",
    "world.track=line",
    "sensor=lidar",
    "reward.obstacle_avoidance.variant=lidar",
]


def test_gymnasium_vector_env_same_step_autoreset():
    env = GymVectorEnv.from_overrides(
        [*EMPTY, "env.n_worlds=2", "env.n_agents=2", "env.max_steps=3"]
    )
    assert env.metadata["autoreset_mode"] == AutoresetMode.SAME_STEP
    obs, info = env.reset(seed=4)
    assert env.observation_space.contains(obs)
    for _ in range(3):
        obs, rew, term, trunc, info = env.step(env.action_space.sample() * 0)
    assert trunc.all() and not term.any()
    assert info["_final_obs"].all() and info["final_obs"].shape == obs.shape
    assert not np.array_equal(info["final_obs"], obs)
    assert (info["end_reason"] == "timeout").all()
    # Gymnasium's own vector tools accept it.
    stats = RecordEpisodeStatistics(env)
    stats.reset(seed=1)
    for _ in range(4):
        stats.step(stats.action_space.sample())
    assert benchmark_vector_step(env, target_duration=0.2) > 0


def test_gymnasium_seeding_is_reproducible():
    over = [*EMPTY, "env.n_worlds=2", "env.n_agents=2", "env.start_jitter=0.05"]
    a, b = GymVectorEnv.from_overrides(over), GymVectorEnv.from_overrides(over)
    oa, _ = a.reset(seed=3)
    ob, _ = b.reset(seed=3)
    np.testing.assert_array_equal(oa, ob)
    # The seed reaches the start jitter: another seed starts the agents elsewhere.
    oc, _ = b.reset(seed=4)
    assert np.abs(oc - oa).max() > 1e-3


def test_pettingzoo_parallel_api():
    env = ParallelSwarmEnv.from_overrides([*EMPTY, "env.n_agents=3", "env.max_steps=50"])
    parallel_api_test(env, num_cycles=120)
    assert env.possible_agents == ["agent_0", "agent_1", "agent_2"]


def test_pettingzoo_seed_test():
    parallel_seed_test(
        lambda: ParallelSwarmEnv.from_overrides([*EMPTY, "env.n_agents=2", "env.start_jitter=0.05"])
    )


PER_WORLD = [
    "world=random_columns",
    "world.layouts=per_world",
    "world.track=random",
    "sensor=lidar",
    "reward.obstacle_avoidance.variant=lidar",
]


def test_gymnasium_worlds_of_their_own_draw_anew_at_the_autoreset():
    env = GymVectorEnv.from_overrides(
        [*PER_WORLD, "env.n_worlds=3", "env.n_agents=2", "env.max_steps=4", "reset=start"]
    )
    obs, _ = env.reset(seed=5)
    batch = env.env.worlds
    seeds = batch.layout_seed.copy()
    columns = [batch.world_columns(w).copy() for w in range(3)]
    assert len(set(seeds.tolist())) == 3
    hover = np.tile(env.env.dynamics.hover_action(), (6, 1))
    for _ in range(4):
        obs, _, term, trunc, info = env.step(hover)
    # Hovering 4 steps: every world times out, and starts again in a layout of its own.
    assert trunc.all() and not term.any() and (info["end_reason"] == "timeout").all()
    assert info["final_obs"].shape == obs.shape == (6, env.single_observation_space.shape[0])
    assert not (set(batch.layout_seed.tolist()) & set(seeds.tolist()))
    for w in range(3):
        assert not np.array_equal(batch.world_columns(w), columns[w])
    # The first observation of the new episode reads the new layout: the rays from the
    # new start formation end on the world's own new columns.
    from swarmkit.sensors.lidar import cast_rays

    sim = env.env
    for w in range(3):
        world = sim.world
        saved = world.columns
        world.columns = batch.world_columns(w)  # cast as in a world of these columns alone
        try:
            want = cast_rays(world, batch.starts[w], np.full(2, batch.start_yaw[w]))
        finally:
            world.columns = saved
        np.testing.assert_allclose(sim.sensor.scan[w], want, atol=1e-5)
        assert (want < 10.0).any()  # some ray hits a column


def test_pettingzoo_api_with_a_layout_of_its_own():
    env = ParallelSwarmEnv.from_overrides([*PER_WORLD, "env.n_agents=3", "env.max_steps=50"])
    parallel_api_test(env, num_cycles=120)
    obs, _ = env.reset(seed=2)
    first = env.env.worlds.layout_seed[0]
    assert env.env.worlds.per_world and first >= 0
    env.reset(seed=3)
    assert env.env.worlds.layout_seed[0] != first
    env.reset(seed=2)
    assert env.env.worlds.layout_seed[0] == first  # a seed gives its layout again

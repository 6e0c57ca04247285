"""The vectorized swarm env: shapes, auto-reset bookkeeping, seeding, checkpoints, bad input."""

from __future__ import annotations

import numpy as np
import pytest

import swarmkit
from swarmkit.core.episode import BOUNDS, RUNNING, TIMEOUT
from swarmkit.core.errors import ConfigError

EMPTY = [
    "world=empty",
    "world.track=line",
    "sensor=lidar",
    "reward.obstacle_avoidance.variant=lidar",
]


def hover(env) -> np.ndarray:
    return np.tile(env.dynamics.hover_action(), (env.num_envs, 1))


def step_in_lockstep(a, b, steps: int, spread: float, seed: int) -> int:
    """Step two envs with the same random actions around hover; they must agree bit for
    bit. Returns how many agents' episodes ended."""
    rng = np.random.default_rng(seed)
    ends = 0
    for _ in range(steps):
        act = rng.uniform(-1, 1, (a.num_envs, 4)) * spread + hover(a)
        oa, ra, da, _ = a.step(act)
        ob, rb, db, _ = b.step(act)
        np.testing.assert_array_equal(oa, ob)
        np.testing.assert_array_equal(ra, rb)
        np.testing.assert_array_equal(da, db)
        ends += int(da.sum())
    return ends


def test_shapes_and_spaces():
    env = swarmkit.make_env(["env.n_worlds=3", "env.n_agents=4"])
    obs = env.reset()
    assert env.num_envs == 12
    assert obs.shape == (12, env.sensor.obs_dim) and obs.dtype == np.float32
    # full state: 18 + 3 (n - 1) + 2 m with m = 5 columns
    assert env.sensor.obs_dim == 18 + 3 * 3 + 2 * 5
    assert env.action_space.shape == (4,)
    obs, rew, dones, infos = env.step(hover(env))
    assert rew.shape == (12,) and dones.shape == (12,) and len(infos) == 12
    assert np.isfinite(obs).all() and np.isfinite(rew).all()


def test_timeout_is_truncation_with_terminal_observation():
    overrides = [
        *EMPTY,
        "env.n_worlds=2",
        "env.n_agents=2",
        "env.start_jitter=0.05",
        "env.max_steps=5",
        "seed=7",
    ]
    env = swarmkit.make_env(overrides)
    ref = swarmkit.make_env([*overrides[:-2], "env.max_steps=6", "seed=7"])
    env.reset()
    ref.reset()
    for _ in range(4):
        _, _, dones, _ = env.step(hover(env))
        ref.step(hover(ref))
        assert not dones.any()
    obs, _, dones, infos = env.step(hover(env))
    ref_obs, _, ref_dones, _ = ref.step(hover(ref))
    assert dones.all() and not ref_dones.any()
    for i, info in enumerate(infos):
        assert info["TimeLimit.truncated"] is True
        assert info["end_reason"] == "timeout" and info["is_success"] is False
        assert info["episode"]["l"] == 5
        # The terminal observation is the one before the reset, bit for bit.
        np.testing.assert_array_equal(info["terminal_observation"], ref_obs[i])
    # The returned observation is the first of the next episode.
    assert not np.array_equal(obs, ref_obs)
    assert (env.steps == 0).all()


def test_one_world_ends_and_the_others_are_untouched():
    overrides = [*EMPTY, "env.n_worlds=3", "env.n_agents=2", "seed=3"]
    env = swarmkit.make_env(overrides)
    ref = swarmkit.make_env(overrides)
    env.reset()
    ref.reset()
    for _ in range(10):
        env.step(hover(env))
        ref.step(hover(ref))
    env.state[1, 0, 2] = 0.05  # agent 0 of world 1 touches the floor
    _, _, dones, infos = env.step(hover(env))
    ref.step(hover(ref))
    assert dones.tolist() == [False, False, True, True, False, False]
    assert infos[2]["end_reason"] == "bounds" and infos[2]["collided"] == "bounds"
    assert infos[3]["collided"] is None  # its neighbour ended with it, without colliding
    assert infos[2]["TimeLimit.truncated"] is False
    assert env.steps.tolist() == [11, 0, 11]
    for w in (0, 2):
        np.testing.assert_array_equal(env.state[w], ref.state[w])
    assert env.reason[1] == BOUNDS and env.reason[0] == RUNNING


@pytest.mark.parametrize("sensor", ["full_state", "lidar"])
def test_after_a_reset_every_observation_matches_a_fresh_one(sensor):
    """Only reset worlds are observed again; the batch equals observing every world."""
    overrides = [f"sensor={sensor}", "world=random_columns", "env.n_worlds=6", "env.n_agents=3"]
    if sensor == "lidar":
        overrides.append("reward.obstacle_avoidance.variant=lidar")
    env = swarmkit.make_env([*overrides, "seed=5"])
    env.reset()
    rng = np.random.default_rng(0)
    resets = 0
    for _ in range(60):
        obs, _, dones, _ = env.step(rng.uniform(-1, 1, (env.num_envs, 4)))
        resets += int(dones.any())
        # The LiDAR's own buffers (scan, sectors) also hold every world's rows, the reset
        # ones included, as a fresh observation of all worlds gives them.
        buffers = [
            getattr(env.sensor, n).copy()
            for n in ("scan", "sector_ranges", "sector_points")
            if hasattr(env.sensor, n)
        ]
        fresh = np.zeros_like(env.obs)
        env.sensor.observe(env.state, env.next_target, env.informed, fresh)
        np.testing.assert_array_equal(obs, fresh.reshape(env.num_envs, -1))
        for before, name in zip(buffers, ("scan", "sector_ranges", "sector_points")):
            assert before.shape[0] == env.n_worlds
            np.testing.assert_array_equal(before, getattr(env.sensor, name))
    assert resets >= 5  # random actions crash often enough to exercise the resets


def test_same_seed_same_actions_give_identical_trajectories():
    overrides = ["env.n_worlds=4", "env.start_jitter=0.05", "env.max_steps=60", "seed=11"]
    a, b = swarmkit.make_env(overrides), swarmkit.make_env(overrides)
    a.seed(5)
    b.seed(5)
    np.testing.assert_array_equal(a.reset(), b.reset())
    step_in_lockstep(a, b, steps=150, spread=0.2, seed=0)
    np.testing.assert_array_equal(a.state, b.state)
    # Another seed gives other start jitter.
    c = swarmkit.make_env(overrides)
    a.seed(5)
    c.seed(6)
    assert not np.array_equal(a.reset(), c.reset())


def test_actions_are_clipped_and_nan_is_refused():
    env = swarmkit.make_env([*EMPTY, "env.n_worlds=2", "env.n_agents=2"])
    twin = swarmkit.make_env([*EMPTY, "env.n_worlds=2", "env.n_agents=2"])
    big = np.full((4, 4), 5.0)
    o1, *_ = env.step(big)
    o2, *_ = twin.step(np.ones((4, 4)))
    np.testing.assert_array_equal(o1, o2)
    bad = hover(env)
    bad[3, 1] = np.nan
    with pytest.raises(ValueError, match=r"action of agent 3 \(world 1, agent 1\)"):
        env.step(bad)
    with pytest.raises(ValueError, match=r"expected \(4, 4\)"):
        env.step(np.zeros((3, 4)))


def test_uninformed_agents_see_no_waypoint():
    env = swarmkit.make_env([*EMPTY, "env.n_worlds=1", "env.n_agents=3", "env.uninformed=[2]"])
    obs = env.reset()
    wp = slice(12, 15)  # lidar layout: v (3), R (9), waypoint (3), ...
    assert np.abs(obs[0, wp]).sum() > 1.0
    np.testing.assert_array_equal(obs[2, wp], 0.0)


def test_bad_env_values_name_the_key():
    with pytest.raises(ConfigError, match=r"env\.n_agents=0: must be at least 1"):
        swarmkit.make_env(["env.n_agents=0"])
    with pytest.raises(ConfigError, match=r"env\.uninformed=\[5\]"):
        swarmkit.make_env(["env.uninformed=[5]"])
    with pytest.raises(ConfigError, match=r"unknown reset plugin 'teleport'"):
        swarmkit.make_env(["reset.name=teleport"])


def test_reward_terms_are_logged_per_term():
    env = swarmkit.make_env(["env.n_worlds=2", "reward.separation.weight=-2", "~reward.cohesion"])
    env.step(hover(env))
    terms = env.reward_term_values()
    assert "cohesion" not in terms and "separation" in terms
    total = sum(terms.values())
    np.testing.assert_allclose(total.ravel(), env.reward.ravel())
    assert env.rewards.weights[env.rewards.names.index("separation")] == -2.0


def test_timeout_reason_code():
    env = swarmkit.make_env([*EMPTY, "env.n_worlds=1", "env.n_agents=1", "env.max_steps=1"])
    env.step(hover(env))
    assert env.done_reasons.tolist() == [TIMEOUT]


def test_a_collision_margin_flies_as_a_wider_body():
    """``agent_radius + collision_margin`` is the radius every episode rule sees."""
    common = ["world.n_columns=20", "reset=random_along_track", "env.n_worlds=6", "seed=2"]
    common += ["env.n_agents=3", "reward.separation.weight=-0.5"]
    wide = swarmkit.make_env([*common, "env.agent_radius=0.35"])
    margin = swarmkit.make_env([*common, "env.agent_radius=0.3", "env.collision_margin=0.05"])
    assert margin.collision_radius == wide.collision_radius == 0.35
    assert margin.params.agent_radius == 0.3
    np.testing.assert_array_equal(wide.reset(), margin.reset())
    ends = step_in_lockstep(wide, margin, steps=120, spread=0.5, seed=1)
    assert ends > 0  # the comparison went through episode ends and resets

    # An agent 0.32 m from a column's surface is clear at 0.3 m and touches at 0.35 m.
    for m, reason in ((0.0, "running"), (0.05, "obstacle")):
        env = swarmkit.make_env(
            ["world.n_columns=1", "env.n_worlds=1", "env.n_agents=1", f"env.collision_margin={m}"]
        )
        env.reset()
        x, y, r = env.world.columns[0, :3]
        env.state[0, 0, 0:3] = (x + r + 0.32, y, 1.5)
        env.state[0, 0, 3:6] = 0.0
        _, _, dones, infos = env.step(hover(env))
        assert bool(dones[0]) == (reason != "running")
        assert infos[0].get("end_reason", "running") == reason


def test_a_margin_set_during_training_flies_as_one_built_in():
    """``set_collision_margin`` changes every rule's radius, reward clearances included."""
    common = ["world.n_columns=20", "reset=random_along_track", "env.n_worlds=6", "seed=2"]
    common += ["env.n_agents=3", "reward.separation.weight=-0.5"]
    moved = swarmkit.make_env([*common, "env.collision_margin=0.05"])
    built = swarmkit.make_env([*common, "env.collision_margin=0.02"])
    moved.set_collision_margin(0.02)
    assert moved.collision_radius == built.collision_radius == pytest.approx(0.32)
    assert moved.collision_margin == pytest.approx(0.02)
    sep = moved.rewards.terms[moved.rewards.names.index("separation")]
    assert sep.clearance == pytest.approx(0.64)
    for env in (moved, built):
        env.seed(5)
    np.testing.assert_array_equal(moved.reset(), built.reset())
    assert step_in_lockstep(moved, built, steps=120, spread=0.5, seed=1) > 0
    # Wider than the margin its world and starts were checked with: refused.
    with pytest.raises(ConfigError, match=r"collision margin 0\.06 m: must lie in \[0, 0\.05\]"):
        moved.set_collision_margin(0.06)


def test_a_negative_collision_margin_is_refused():
    with pytest.raises(ConfigError, match=r"env\.collision_margin=-0\.1: must be >= 0"):
        swarmkit.make_env(["env.collision_margin=-0.1"])


def test_make_env_takes_overrides_as_keyword_arguments():
    env = swarmkit.make_env(
        ["world=empty", "world.track=line", "sensor=lidar"],
        seed=3,
        **{"env.n_worlds": 2, "env.uninformed": [1], "reward.obstacle_avoidance.variant": "lidar"},
    )
    assert (env.n_worlds, env.num_envs, env.seed_value) == (2, 8, 3)
    assert env.informed.tolist() == [[True, False, True, True]] * 2
    with pytest.raises(ConfigError, match="n_wrolds"):
        swarmkit.make_env(**{"env.n_wrolds": 2})


def test_the_vec_env_is_a_face_over_the_simulation():
    from swarmkit.core.env import SwarmVecEnv
    from swarmkit.core.simulation import Simulation

    env = swarmkit.make_env(
        ["env.n_worlds=2", "world=empty", "world.track=line", "sensor=lidar"],
        **{"reward.obstacle_avoidance.variant": "lidar"},
    )
    assert isinstance(env.sim, Simulation) and not isinstance(env.sim, SwarmVecEnv)
    assert env.state is env.sim.state and env.world is env.sim.world
    # SB3's set_attr reaches the simulation's attributes, where the step reads them.
    env.set_attr("seed_value", 11)
    assert env.sim.seed_value == 11

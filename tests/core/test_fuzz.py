"""Random, extreme and non-finite actions through ``SwarmVecEnv.step`` and its adapters.

Every action the env is given is either refused (NaN or inf, naming the agent, nothing
stepped) or clipped to [-1, 1]; whatever the clipped actions do to the quadrotors
(tumbling at the largest body rates, full thrust out of the bounds, free fall to the
floor), every observation, reward and state stays finite and every episode ends by the
rules. The default suite flies 10^5 agent-steps per sensor, ``-m slow`` 10^7.
"""

from __future__ import annotations

import re
from dataclasses import dataclass, field

import numpy as np
import pytest

import swarmkit
from swarmkit.core.adapters import GymVectorEnv, ParallelSwarmEnv
from swarmkit.core.episode import BOUNDS, END_REASONS, RUNNING

# random_columns (100 columns of 0.2 m around the track): a world with obstacles.
SENSORS = {
    "full_state": ["sensor=full_state"],
    "lidar": ["sensor=lidar", "reward.obstacle_avoidance.variant=lidar"],
}
# Finite values far outside [-1, 1] (and the smallest subnormal), drawn into actions.
EXTREMES = np.array([-1e300, -1e9, -1.0, 0.0, 5e-324, 1.0, 1e9, 1e300])
NON_FINITE = np.array([np.nan, np.inf, -np.inf])


@dataclass
class Tally:
    """What a fuzz run saw."""

    agent_steps: int = 0
    refused: int = 0
    ends: dict[str, int] = field(default_factory=lambda: dict.fromkeys(END_REASONS, 0))
    max_speed: float = 0.0  # m/s
    max_rates: np.ndarray = field(default_factory=lambda: np.zeros(3))  # rad/s, per body axis
    rate_limits: tuple[float, ...] = ()  # rad/s, the body rates that actions of +-1 command


def fuzz(overrides: list[str], agent_steps: int, n_worlds: int, seed: int = 0) -> Tally:
    """Step an env of ``n_worlds`` x 4 agents with fuzzed actions for ``agent_steps``.

    Half of the worlds hold one corner of the action box (each action at -1e9 or +1e9,
    so thrust and every body rate saturate) for a whole episode; the others draw every
    action afresh, uniform in [-1.5, 1.5] with 30% of the values taken from EXTREMES.
    Every seventh step one agent's action gets a NaN or an inf instead: the step must be
    refused, naming that agent, and leave the env as it was.
    """
    env = swarmkit.make_env([*overrides, f"env.n_worlds={n_worlds}", "env.n_agents=4"])
    rng = np.random.default_rng(seed)
    W, A, ad = env.n_worlds, env.n_agents, env.dynamics.action_dim
    lo, hi, r = env.world.bounds_lo, env.world.bounds_hi, env.collision_radius
    held = rng.choice([-1e9, 1e9], (W, ad))
    holding = rng.random(W) < 0.5
    tally = Tally(rate_limits=tuple(env.dynamics.params.body_rate_max))
    obs = env.reset()
    k = 0
    while tally.agent_steps < agent_steps:
        k += 1
        fresh = rng.uniform(-1.5, 1.5, (W * A, ad))
        pick = rng.random(fresh.shape) < 0.3
        fresh[pick] = rng.choice(EXTREMES, pick.sum())
        actions = np.where(np.repeat(holding, A)[:, None], np.repeat(held, A, axis=0), fresh)
        if k % 7 == 0:
            i = int(rng.integers(W * A))
            actions[i, rng.integers(ad)] = rng.choice(NON_FINITE)
            before = env.state.copy(), env.steps.copy(), env.obs.copy()
            name = f"action of agent {i} (world {i // A}, agent {i % A})"
            with pytest.raises(ValueError, match=re.escape(name)):
                env.step(actions)
            assert np.array_equal(env.state, before[0]) and np.array_equal(env.steps, before[1])
            assert np.array_equal(env.obs, before[2])
            tally.refused += 1
            continue
        # Finite values are clipped to [-1, 1], the box the dynamics read.
        clipped = env.check_actions(actions).reshape(W * A, ad)
        np.testing.assert_array_equal(clipped, np.clip(actions, -1.0, 1.0))
        obs, rewards, dones, infos = env.step(actions)
        tally.agent_steps += W * A
        assert np.isfinite(obs).all() and np.isfinite(rewards).all()
        assert np.isfinite(env.state).all() and np.isfinite(env.terminal_obs).all()
        assert np.isfinite(env.terminal_state).all() and np.isfinite(env.done_returns).all()
        for reason in env.done_reasons:
            tally.ends[END_REASONS[reason]] += 1
        assert np.all(env.done_steps <= env.params.max_steps)
        # A world still running has every agent inside its bounds and off the columns:
        # whatever left them ended its episode in the same step.
        running = np.ones(W, dtype=bool)
        running[env.done_worlds] = False
        p = env.state[running, :, 0:3]
        assert np.all((p - r >= lo) & (p + r <= hi))
        assert np.all(env.esdf[running] >= r)
        assert np.all(env.reason[running] == RUNNING)
        v = env.state[running, :, 3:6]
        if v.size:
            tally.max_speed = max(tally.max_speed, float(np.linalg.norm(v, axis=-1).max()))
            rates = np.abs(env.state[running, :, 10:13]).reshape(-1, 3).max(axis=0)
            tally.max_rates = np.maximum(tally.max_rates, rates)
        # A world that ended draws a new corner (and whether to hold it) for its next episode.
        done = env.done_worlds
        held[done] = rng.choice([-1e9, 1e9], (len(done), ad))
        holding[done] = rng.random(len(done)) < 0.5
    return tally


def check(tally: Tally) -> None:
    rate_max = np.array(tally.rate_limits)
    # Saturated commands reach the largest roll and pitch rates (tumbling) and end by
    # leaving the bounds or meeting the floor; a run this long ends hundreds of episodes.
    # Yaw turns slower (kappa's torque, ~9 rad/s^2) than such an episode lasts: measured
    # 0.84 rad/s of 3.
    assert np.all(tally.max_rates[:2] >= 0.9 * rate_max[:2]), tally.max_rates
    assert tally.max_rates[2] >= 0.2 * rate_max[2], tally.max_rates
    assert tally.max_speed > 4.0, tally.max_speed
    assert tally.ends[END_REASONS[BOUNDS]] > 0.5 * sum(tally.ends.values()) > 0, tally.ends
    assert tally.refused > 0


@pytest.mark.parametrize("sensor", list(SENSORS))
def test_fuzzed_actions_keep_every_number_finite(sensor):
    # 10^5 agent-steps: 64 worlds of 4 agents for 391 steps (measured with full_state:
    # 739 episodes, 721 of them ended by the bounds or the floor, 18 by two agents
    # meeting; roll and pitch rates up to 6.3 rad/s, speeds up to 7.8 m/s).
    tally = fuzz(SENSORS[sensor], 100_000, n_worlds=64)
    assert tally.agent_steps >= 100_000
    check(tally)


@pytest.mark.slow
@pytest.mark.parametrize("sensor", list(SENSORS))
def test_ten_million_fuzzed_agent_steps_keep_every_number_finite(sensor):
    tally = fuzz(SENSORS[sensor], 10_000_000, n_worlds=256, seed=1)
    assert tally.agent_steps >= 10_000_000
    check(tally)
    print(f"\n{sensor}: {tally}")


def test_gymnasium_adapter_refuses_non_finite_actions_naming_the_agent():
    env = GymVectorEnv.from_overrides([*SENSORS["lidar"], "env.n_worlds=2", "env.n_agents=3"])
    env.reset(seed=0)
    actions = np.zeros((6, 4), dtype=np.float32)
    actions[4, 2] = np.inf
    state = env.env.state.copy()
    with pytest.raises(ValueError, match=re.escape("action of agent 4 (world 1, agent 1)")):
        env.step(actions)
    np.testing.assert_array_equal(env.env.state, state)
    # Finite extremes are clipped: +-1e30 steps exactly as +-1.
    actions[4, 2] = 1e30
    big = env.step(actions)
    env.reset(seed=0)
    actions[4, 2] = 1.0
    one = env.step(actions)
    np.testing.assert_array_equal(big[0], one[0])
    np.testing.assert_array_equal(big[1], one[1])


def test_pettingzoo_adapter_refuses_non_finite_actions_naming_the_agent():
    env = ParallelSwarmEnv.from_overrides([*SENSORS["full_state"], "env.n_agents=3"])
    env.reset(seed=0)
    state = env.env.state.copy()
    actions = {a: np.zeros(4) for a in env.agents}
    actions["agent_2"] = np.array([0.0, np.nan, 0.0, 0.0])
    with pytest.raises(ValueError, match=re.escape("action of agent 2 (world 0, agent 2)")):
        env.step(actions)
    np.testing.assert_array_equal(env.env.state, state)
    assert env.agents == ["agent_0", "agent_1", "agent_2"]  # nothing stepped, nothing ended
    actions["agent_2"] = np.array([0.0, -1e9, 0.0, 0.0])
    obs, rewards, *_ = env.step(actions)
    assert all(np.isfinite(o).all() for o in obs.values())
    assert all(np.isfinite(r) for r in rewards.values())


def test_a_state_that_is_not_a_number_ends_its_episode_at_once():
    # States no action can reach, written by hand: a zero quaternion (0 / 0 when the
    # step renormalizes it) makes the agent's position NaN. The bounds test is written
    # so that NaN fails it: the world ends as out of bounds in that very step and starts
    # afresh, instead of flying NaN until the time limit.
    env = swarmkit.make_env([*SENSORS["lidar"], "env.n_worlds=3", "env.n_agents=2"])
    env.reset()
    env.state[1, 0, 6:10] = 0.0
    hover = np.tile(env.dynamics.hover_action(), (env.num_envs, 1))
    obs, rewards, dones, _ = env.step(hover)
    assert env.done_worlds.tolist() == [1] and env.done_reasons.tolist() == [BOUNDS]
    assert np.isnan(env.terminal_state[0, 0, 0:3]).all()
    assert dones.tolist() == [False, False, True, True, False, False]
    assert np.isfinite(env.state).all() and np.isfinite(obs).all()

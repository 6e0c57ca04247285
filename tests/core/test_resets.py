"""Reset strategies: checkpoint buffers (thesis section 4.2.5), random starts and rewinds."""

from __future__ import annotations

import numpy as np
import pytest

import swarmkit
from swarmkit.core.episode import AGENT, OBSTACLE, RUNNING
from swarmkit.core.errors import ConfigError

BASE = ["world=empty", "world.track=3", "sensor=lidar", "reward.obstacle_avoidance.variant=lidar"]


def checkpoint_env(**params):
    """A small env with checkpoint resets, one buffer per world unless ``shared``."""
    params = {"shared": "false", "capacity": 8, **params}
    extra = [f"reset.{k}={v}" for k, v in params.items()]
    return swarmkit.make_env(
        [*BASE, "env.n_worlds=3", "env.n_agents=2", "reset=checkpoint", *extra]
    )


def pass_waypoint(env, world, agent, new_index):
    """Pretend ``agent`` of ``world`` just passed waypoint ``new_index - 1``."""
    env.wp_index[world, agent] = new_index
    passed = np.zeros((env.n_worlds, env.n_agents), dtype=bool)
    passed[world, agent] = True
    env.reset_strategy.after_step(passed, np.full(env.n_worlds, RUNNING, dtype=np.int8))


def save_world_2(env) -> np.ndarray:
    """Hover 20 steps, move world 2's swarm, save it as a checkpoint; returns its state."""
    for _ in range(20):
        env.step(np.tile(env.dynamics.hover_action(), (env.num_envs, 1)))
    env.state[2, :, 0:3] += np.array([4.0, 0.5, 0.2])
    env.wp_index[2] = [1, 0]
    saved_state = env.state[2].copy()
    pass_waypoint(env, 2, 0, 1)
    return saved_state


def test_buffer_keeps_capacity_and_replaces_the_oldest():
    env = checkpoint_env(p_save=1.0, capacity=3)
    cp = env.reset_strategy
    for i in range(5):
        env.state[1, :, 0] = float(i)  # a recognisable swarm state
        pass_waypoint(env, 1, 0, 1)
    assert cp.count[1].tolist() == [3, 0]
    # Saves 0, 1, 2 filled the buffer; 3 and 4 replaced 0 and 1.
    assert sorted(cp.state[1, 0, :, 0, 0].tolist()) == [2.0, 3.0, 4.0]
    assert cp.count[0].sum() == 0 and cp.count[2].sum() == 0


def test_no_checkpoint_from_a_finished_world():
    env = checkpoint_env(p_save=1.0)
    env.wp_index[0, 0] = 1
    passed = np.zeros((3, 2), dtype=bool)
    passed[0, 0] = True
    env.reset_strategy.after_step(passed, np.array([OBSTACLE, RUNNING, RUNNING], dtype=np.int8))
    assert env.reset_strategy.count.sum() == 0


def test_restored_state_equals_saved_state():
    env = checkpoint_env(p_save=1.0, p_reset=1.0)
    saved_state = save_world_2(env)
    env.reset_worlds(np.array([2]))
    np.testing.assert_array_equal(env.state[2], saved_state)
    assert env.wp_index[2].tolist() == [1, 0]
    assert env.steps[2] == 0
    # Worlds without checkpoints start at the track's start.
    env.reset_worlds(np.array([0]))
    np.testing.assert_allclose(env.state[0, :, 0:3], env.track.starts[:2])


def test_p_reset_splits_restores_and_starts():
    env = checkpoint_env(p_save=1.0, p_reset=0.5)
    env.state[:, :, 0] = 100.0
    for w in range(3):
        pass_waypoint(env, w, 0, 1)
    restored = 0
    for _ in range(200):
        env.reset_worlds(np.arange(3))
        restored += int((env.state[:, 0, 0] == 100.0).sum())
        env.state[:, :, 0] = 100.0  # the buffer keeps the saved value
    share = restored / 600
    assert 0.42 < share < 0.58, share


def test_random_along_track_starts_on_the_polyline():
    env = swarmkit.make_env(
        [
            *BASE,
            "env.n_worlds=64",
            "env.n_agents=1",
            "reset=random_along_track",
            "reset.p_random=1.0",
        ]
    )
    env.reset_worlds(np.arange(64))
    track = env.track
    pts = np.vstack([track.start_centre[None], track.positions])
    heading = np.arctan2(*np.diff(pts, axis=0)[:, 1::-1].T)
    offset = track.starts[0] - track.start_centre
    for w in range(64):
        k = env.wp_index[w, 0]
        turn = heading[k] - heading[0]
        c, s = np.cos(turn), np.sin(turn)
        rotated = np.array(
            [c * offset[0] - s * offset[1], s * offset[0] + c * offset[1], offset[2]]
        )
        centre = env.state[w, 0, 0:3] - rotated
        a, b = pts[k], pts[k + 1]
        u = np.dot(centre - a, b - a) / np.dot(b - a, b - a)
        assert -1e-9 <= u <= 1 + 1e-9
        assert np.linalg.norm(a + u * (b - a) - centre) < 1e-6
    assert len(set(env.wp_index[:, 0].tolist())) > 1


def test_shared_buffer_takes_saves_from_every_world_in_order():
    env = swarmkit.make_env(
        [*BASE, "env.n_worlds=5", "env.n_agents=2", "reset=checkpoint"]
        + ["reset.p_save=1.0", "reset.capacity=3"]
    )
    cp = env.reset_strategy
    assert cp.state.shape[0] == 1 and cp.count.shape == (1, env.max_waypoints)
    env.state[:, :, 0] = np.arange(5.0)[:, None]  # world w's swarm is at x = w
    env.wp_index[:, 0] = 1
    passed = np.zeros((5, 2), dtype=bool)
    passed[[0, 2, 3, 4], 0] = True  # four worlds pass waypoint 0 in the same step
    env.reset_strategy.after_step(passed, np.full(5, RUNNING, dtype=np.int8))
    # Slots are taken in world order; the first of four saves is replaced by the fourth.
    assert cp.count.tolist() == [[3, 0]]  # track 3: two waypoints
    assert cp.state[0, 0, :, 0, 0].tolist() == [4.0, 2.0, 3.0]
    assert cp.next_slot[0, 0] == 1
    env.state[1, :, 0] = 9.0
    pass_waypoint(env, 1, 0, 1)
    assert cp.state[0, 0, :, 0, 0].tolist() == [4.0, 9.0, 3.0]


def test_shared_checkpoint_restores_another_world_exactly():
    env = checkpoint_env(p_save=1.0, p_reset=1.0, shared="true")
    saved_state = save_world_2(env)
    env.reset_worlds(np.array([0]))  # world 0 restarts from world 2's checkpoint
    np.testing.assert_array_equal(env.state[0], saved_state)
    assert env.wp_index[0].tolist() == [1, 0]


def test_default_pool_holds_256_checkpoints_per_waypoint_for_all_worlds():
    env = swarmkit.make_env([*BASE, "env.n_worlds=3", "env.n_agents=2", "reset=checkpoint"])
    cp = env.reset_strategy
    assert cp.params.shared and cp.params.capacity == 256
    # track 3: two waypoints; 2 agents of 23 state entries.
    assert cp.state.shape == (1, 2, 256, 2, 23)


# -- rewind resets ---------------------------------------------------------------------


def rewind_env(extra=(), base=BASE, n_worlds=3):
    """Rewind resets that always rewind, states kept every 0.5 s (25 steps), 1 s back."""
    return swarmkit.make_env(
        [*base, f"env.n_worlds={n_worlds}", "env.n_agents=2", "reset=rewind"]
        + ["reset.p_rewind=1.0", "reset.back=1.0", "reset.every=0.5", *extra]
    )


def hover_until(env, steps, kept):
    """Hover until world 0's episode is ``steps`` long, keeping its state at every step.

    Hovering holds the state still, so each step also moves world 0's swarm 1 mm along
    x: every step's state differs from the others.
    """
    hover = np.tile(env.dynamics.hover_action(), (env.num_envs, 1))
    while env.steps[0] < steps:
        env.state[0, :, 0] += 0.001
        env.step_arrays(hover)
        kept[int(env.steps[0])] = (env.state[0].copy(), env.wp_index[0].copy())


def crash_world_0(env):
    """Put world 0's second agent on its first: the next step ends it in an agent contact."""
    env.state[0, 1, 0:3] = env.state[0, 0, 0:3]
    env.step_arrays(np.tile(env.dynamics.hover_action(), (env.num_envs, 1)))
    assert env.done_worlds.tolist() == [0] and env.done_reasons.tolist() == [AGENT]


def test_a_crash_restarts_from_the_state_kept_a_second_before_it():
    env = rewind_env()
    kept = {}
    hover_until(env, 120, kept)
    # States were kept after steps 25, 50, 75 and 100 of the episode; the ring holds the
    # last three. The crash comes at step 121, and 1 s (50 steps) before it the latest
    # kept is step 50.
    crash_world_0(env)
    state, wp = kept[50]
    assert np.array_equal(env.state[0], state) and np.array_equal(env.wp_index[0], wp)
    assert env.steps[0] == 0 and env.reset_strategy.n_rewound == 1
    assert env.steps[1] == 121  # the other worlds fly on


def test_a_crash_too_early_or_past_max_rewinds_starts_at_the_track_start():
    env = rewind_env(["reset.max_rewinds=1"])
    start = env.state[0].copy()  # no start jitter in this env: every start is the same
    kept = {}
    hover_until(env, 30, kept)
    crash_world_0(env)  # at step 31 only step 25 is kept, 6 steps before
    assert np.array_equal(env.state[0], start) and env.reset_strategy.n_rewound == 0
    hover_until(env, 120, kept)
    crash_world_0(env)
    assert np.array_equal(env.state[0], kept[50][0])  # the first rewind of this crash
    hover_until(env, 120, kept)
    crash_world_0(env)  # max_rewinds=1 spent: a fresh start
    assert np.array_equal(env.state[0], start) and env.reset_strategy.n_rewound == 1


def test_p_rewind_zero_always_starts_at_the_track_start():
    env = rewind_env(["reset.p_rewind=0.0"])
    start = env.state[0].copy()
    kept = {}
    hover_until(env, 120, kept)
    crash_world_0(env)
    assert np.array_equal(env.state[0], start) and env.reset_strategy.n_rewound == 0


def test_a_rewound_world_flies_the_layout_and_track_it_crashed_in():
    per_world = ["sensor=lidar", "reward.obstacle_avoidance.variant=lidar"]
    per_world += ["world.layouts=per_world", "world.track=random"]
    env = rewind_env(base=per_world, n_worlds=4)
    b = env.worlds
    seed, waypoints = int(b.layout_seed[0]), b.wp_position[0].copy()
    columns = b.world_columns(0).copy()
    kept = {}
    hover_until(env, 120, kept)
    crash_world_0(env)
    assert int(b.layout_seed[0]) == seed
    assert np.array_equal(b.wp_position[0], waypoints)
    assert np.array_equal(b.world_columns(0), columns)
    assert np.array_equal(env.state[0], kept[50][0])


def test_rewind_refuses_an_end_it_cannot_rewind():
    with pytest.raises(ConfigError, match=r"reset.ends.*'timeout'"):
        rewind_env(["reset.ends=[timeout]"])
    with pytest.raises(ConfigError, match=r"reset.ends.*at least one"):
        rewind_env(["reset.ends=[]"])

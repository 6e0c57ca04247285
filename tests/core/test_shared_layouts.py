"""``world.layouts=shared`` (the default) flies exactly as the simulator did before worlds
had layouts of their own: seeded rollouts match digests recorded with that version."""

from __future__ import annotations

import hashlib

import numpy as np
import pytest

import swarmkit

# sha256 of every step's observations, rewards, dones, states and waypoint indices, recorded
# with the simulator of one shared World (before per-world layouts) on this project's CI
# machine kind (x86-64, Numba's default code generation).
DIGESTS = {
    "full_state_track2": (
        ["world.track=2", "env.n_worlds=6", "seed=5", "env.start_jitter=0.05"],
        "aa5d4c725b83d1015f9610bda895e93b44978959325a8ea2434e27956b23b5c2",
    ),
    "lidar_track4_checkpoint": (
        ["sensor=lidar", "reward.obstacle_avoidance.variant=lidar", "world.track=4",
         "env.n_worlds=6", "seed=7", "reset=checkpoint", "reset.p_save=1.0",
         "reset.p_reset=0.7"],
        "f21d75dc6d16abce7e4a8dc9f38a31ff2a6e51c06f760893c15acf6378c317bc",
    ),
    "forest_along_track": (
        ["+experiment=pacnav_forest", "env.n_worlds=4", "seed=2", "reset=random_along_track"],
        "8cd4cd74c4a1b2416342ae2b988445bbaec308d43ddbe082d002c43008d4e7dd",
    ),
}  # fmt: skip


def rollout_digest(overrides: list[str], steps: int = 400) -> str:
    env = swarmkit.make_env(overrides)
    rng = np.random.default_rng(11)
    h = hashlib.sha256()
    obs = env.reset()
    h.update(np.ascontiguousarray(obs).tobytes())
    hover = env.dynamics.hover_action()
    for _ in range(steps):
        a = hover + 0.3 * rng.standard_normal((env.num_envs, len(hover)))
        obs, rew, done = env.step_arrays(a)
        for x in (obs, rew, done, env.state, env.wp_index):
            h.update(np.ascontiguousarray(x).tobytes())
    return h.hexdigest()


@pytest.mark.parametrize("case", list(DIGESTS))
def test_shared_layouts_reproduce_the_earlier_rollouts_bit_for_bit(case):
    overrides, digest = DIGESTS[case]
    assert rollout_digest(overrides) == digest

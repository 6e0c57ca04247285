"""Every registered plugin of every kind builds from its config and steps for 100 steps.

Parametrized over the registries, so a new plugin is tested without new test code.
"""

from __future__ import annotations

import numpy as np
import pytest
from omegaconf import OmegaConf

import swarmkit
from swarmkit.core.config import conf_dir
from swarmkit.core.registry import REGISTRIES

# Overrides that some plugins need to be paired with to make sense.
NEEDS: dict[tuple[str, str], list[str]] = {
    ("sensor", "lidar"): ["reward.obstacle_avoidance.variant=lidar"],
}
# Worlds need a sensor that works on any world and, for files, a mesh.
WORLD_BASE = ["sensor=lidar", "reward.obstacle_avoidance.variant=lidar"]


def cases():
    for kind, registry in REGISTRIES.items():
        for name in registry.names():
            yield pytest.param(kind, name, id=f"{kind}-{name}")


def overrides_for(kind: str, name: str, mesh_world: list[str], bank: list[str]) -> list[str]:
    has_yaml = (conf_dir() / kind / f"{name}.yaml").is_file()
    base = ["env.n_worlds=2", "env.n_agents=3", "env.start_jitter=0.02"]
    if kind == "world":
        if name == "mesh":
            sel = mesh_world
        elif name == "mesh_bank":
            sel = ["world=mesh_bank", f"world.paths=[{','.join(bank)}]", "world.track=random",
                   "world.random_track.n_waypoints=[1,1]", "world.floor_z=0"]
        else:
            sel = [f"world={name}"] if has_yaml else [f"world.name={name}"]
        return [*base, *WORLD_BASE, *sel]
    if kind == "reward":
        # A term outside the default reward mapping joins it under a key of its own.
        default = OmegaConf.load(conf_dir() / "reward" / "default.yaml")
        if name in default:
            return base
        return [*base, f"+reward.probe.term={name}", "+reward.probe.weight=1.0"]
    if kind == "controller":
        return base
    sel = [f"{kind}={name}"] if has_yaml else [f"{kind}.name={name}"]
    return [*base, *sel, *NEEDS.get((kind, name), [])]


@pytest.mark.parametrize(("kind", "name"), list(cases()))
def test_plugin_builds_and_steps(kind, name, mesh_world_overrides, two_maps):
    env = swarmkit.make_env(overrides_for(kind, name, mesh_world_overrides, two_maps))
    if kind == "reward":
        terms = [type(t).plugin_name for t in env.rewards.terms]
        assert name in terms
    controller = None
    if kind == "controller":
        controller = REGISTRIES["controller"].build(name, {}, "controller", env=env)
    rng = np.random.default_rng(0)
    obs = env.reset()
    start = env.positions.reshape(-1, 3).copy()
    first = obs.copy()
    moved = np.zeros(env.num_envs)  # farthest each agent got from its episode's start
    for _ in range(100):
        if controller is not None:
            action = controller.act(obs)
        else:
            action = np.tile(env.dynamics.hover_action(), (env.num_envs, 1))
            action = action + 0.02 * rng.standard_normal(action.shape)
        obs, rew, dones, infos = env.step(action)
        assert np.isfinite(obs).all() and np.isfinite(rew).all()
        pos = env.positions.reshape(-1, 3)
        if controller is None:
            drift = np.abs(pos[:, 2] - start[:, 2])  # near-hover: the height held
        else:
            drift = np.linalg.norm(pos - start, axis=-1)  # a controller: off to its waypoint
        moved = np.maximum(moved, np.where(dones, 0.0, drift))
        start[dones] = pos[dones]  # an ended episode starts again from its reset
    assert np.isfinite(env.state).all()
    # Each agent sees its own situation: no two agents' first observations are alike.
    n = env.num_envs
    gaps = np.abs(first[:, None, :] - first[None, :, :]).max(axis=-1)
    assert gaps[~np.eye(n, dtype=bool)].min() > 1e-6
    if controller is None:
        # Near-hover for 2 s: every agent holds its height within 0.3 m (falling, it
        # would drop 0.5 g t^2 = 19.6 m).
        assert moved.max() < 0.3
    else:
        # A controller flies off towards its waypoint instead.
        assert moved.max() > 0.5

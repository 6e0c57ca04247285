"""The simulation behind Stable-Baselines3's ``VecEnv`` interface: what users train with.

``SwarmVecEnv`` is a thin face over :class:`~swarmkit.core.simulation.Simulation`: one
SB3 "env" per agent of every world, sharing one policy (thesis section 3.2). A finished
world's agents report ``dones`` with the terminal observation in ``infos`` and start the
next episode in the same step. Everything else (arrays, plugins, episode rules) is the
simulation's, read through this object.
"""

from __future__ import annotations

import time
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np
from stable_baselines3.common.vec_env.base_vec_env import VecEnv

from swarmkit.core.episode import END_REASONS, SUCCESS, TIMEOUT
from swarmkit.core.simulation import EnvParams, Simulation, split_plugin, to_plain

__all__ = ["EnvParams", "Simulation", "SwarmVecEnv", "make_env", "split_plugin", "to_plain"]


class SwarmVecEnv(VecEnv):
    """``n_worlds * n_agents`` agents of a :class:`Simulation` as SB3 vectorized envs.

    Built from a config mapping or around an existing simulation. Attributes this class
    does not define (``state``, ``world``, ``sensor``, ``rewards``, ``step_arrays`` ...)
    are the simulation's.
    """

    render_mode = None

    def __init__(self, cfg: Mapping[str, Any] | Simulation) -> None:
        self.sim = cfg if isinstance(cfg, Simulation) else Simulation(cfg)
        super().__init__(self.sim.num_agents, self.sim.observation_space, self.sim.action_space)
        self._actions = None

    def __getattr__(self, name: str) -> Any:
        # Only reached for names this object lacks: the simulation's arrays and parts.
        sim = self.__dict__.get("sim")
        if sim is None:
            raise AttributeError(name)
        return getattr(sim, name)

    def reset(self):
        seed = self._seeds[0]
        obs = self.sim.reset(seed)
        self._reset_seeds()
        self._reset_options()
        return obs

    def step_async(self, actions) -> None:
        self._actions = actions

    def step_wait(self):
        assert self._actions is not None, "step_async must be called before step_wait"
        sim = self.sim
        obs, rewards, dones = sim.step_arrays(self._actions)
        self._actions = None
        infos: list[dict[str, Any]] = [{} for _ in range(self.num_envs)]
        now = time.time()
        A = sim.n_agents
        # Only finished worlds carry information; this loop runs over their agents.
        for j, w in enumerate(sim.done_worlds):
            reason = int(sim.done_reasons[j])
            for a in range(A):
                infos[w * A + a] = {
                    "terminal_observation": sim.terminal_obs[j, a],
                    "TimeLimit.truncated": reason == TIMEOUT,
                    "end_reason": END_REASONS[reason],
                    "is_success": reason == SUCCESS,
                    "waypoints_passed": int(sim.done_waypoints[j, a]),
                    "collided": END_REASONS[sim.done_collided[j, a]]
                    if sim.done_collided[j, a]
                    else None,
                    "episode": {
                        "r": float(sim.done_returns[j, a]),
                        "l": int(sim.done_steps[j]),
                        "t": now - float(sim.episode_start_time[w]),
                    },
                }
        return obs.copy(), rewards, dones, infos

    def close(self) -> None:
        pass

    def _indices(self, indices) -> Sequence[int]:
        return list(self._get_indices(indices))

    def get_attr(self, attr_name: str, indices=None) -> list[Any]:
        return [getattr(self, attr_name)] * len(self._indices(indices))

    def set_attr(self, attr_name: str, value: Any, indices=None) -> None:
        # A name of the simulation's is set there, where the step reads it.
        own = attr_name in self.__dict__ or not hasattr(self.sim, attr_name)
        setattr(self if own else self.sim, attr_name, value)

    def env_method(
        self, method_name: str, *method_args, indices=None, **method_kwargs
    ) -> list[Any]:
        result = getattr(self, method_name)(*method_args, **method_kwargs)
        return [result] * len(self._indices(indices))

    def env_is_wrapped(self, wrapper_class, indices=None) -> list[bool]:
        return [False] * len(self._indices(indices))

    def seed(self, seed: int | None = None) -> Sequence[None | int]:
        if seed is None:
            seed = int(np.random.SeedSequence().entropy % (2**31))
        self._seeds = [seed + i for i in range(self.num_envs)]
        return self._seeds


def _override_value(value: Any) -> str:
    """A Python value as Hydra override syntax."""
    if isinstance(value, bool):
        return "true" if value else "false"
    if value is None:
        return "null"
    if isinstance(value, (list, tuple)):
        return "[" + ",".join(_override_value(v) for v in value) + "]"
    return str(value)


def make_env(overrides: Sequence[str] = (), **values: Any) -> SwarmVecEnv:
    """Compose the configs with ``overrides`` (as the CLI does) and build the env.

    Keyword arguments are more overrides, ``key=value`` by the config key:
    ``make_env(["sensor=lidar"], seed=3, **{"env.n_worlds": 8})``.
    """
    from swarmkit.core.config import compose

    extra = [f"{key}={_override_value(value)}" for key, value in values.items()]
    return SwarmVecEnv(compose([*overrides, *extra]))

"""The swarm env behind other libraries' interfaces.

- :class:`GymVectorEnv`: a Gymnasium ``VectorEnv`` over every agent of every world,
  autoreset mode SAME_STEP (the observation after a finished episode is the first of
  the next one; the last one is in ``infos["final_obs"]``, masked by ``"_final_obs"``).
- :class:`ParallelSwarmEnv`: a PettingZoo ``ParallelEnv`` for one world, one
  PettingZoo agent per quadrotor. When the world's episode ends every agent is done
  and ``agents`` empties until the next ``reset``.

Both are faces over the :class:`~swarmkit.core.simulation.Simulation`, as SB3's
``SwarmVecEnv`` is; they take a simulation or a ``SwarmVecEnv`` (and use its simulation).
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import gymnasium
import numpy as np
from gymnasium.vector import AutoresetMode
from gymnasium.vector.utils import batch_space
from pettingzoo import ParallelEnv

from swarmkit.core.config import compose
from swarmkit.core.env import SwarmVecEnv
from swarmkit.core.episode import END_REASONS, TIMEOUT
from swarmkit.core.simulation import Simulation


class GymVectorEnv(gymnasium.vector.VectorEnv):
    metadata = {"autoreset_mode": AutoresetMode.SAME_STEP, "render_modes": []}

    def __init__(self, env: Simulation | SwarmVecEnv) -> None:
        env = env.sim if isinstance(env, SwarmVecEnv) else env
        self.env = env
        self.num_envs = env.num_agents
        self.single_observation_space = env.observation_space
        self.single_action_space = env.action_space
        self.observation_space = batch_space(env.observation_space, env.num_agents)
        self.action_space = batch_space(env.action_space, env.num_agents)
        self.render_mode = None

    @classmethod
    def from_overrides(cls, overrides: Sequence[str] = ()) -> GymVectorEnv:
        return cls(Simulation(compose(list(overrides))))

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):
        return self.env.reset(seed), {}

    def step(self, actions):
        env = self.env
        obs, rewards, dones = env.step_arrays(actions)
        A = env.n_agents
        timeout = np.zeros(env.n_worlds, dtype=bool)
        timeout[env.done_worlds] = env.done_reasons == TIMEOUT
        timeout = np.repeat(timeout, A)
        infos: dict[str, Any] = {}
        if len(env.done_worlds):
            final = np.zeros((env.num_agents, env.observation_space.shape[0]), dtype=np.float32)
            rows = (env.done_worlds[:, None] * A + np.arange(A)[None]).ravel()
            final[rows] = env.terminal_obs.reshape(len(rows), -1)
            reasons = np.full(env.num_agents, "", dtype=object)
            reasons[rows] = np.repeat([END_REASONS[r] for r in env.done_reasons], A)
            infos = {
                "final_obs": final,
                "_final_obs": dones.copy(),
                "end_reason": reasons,
                "_end_reason": dones.copy(),
            }
        return obs.copy(), rewards.astype(np.float64), dones & ~timeout, dones & timeout, infos

    def close_extras(self, **kwargs: Any) -> None:
        pass


class ParallelSwarmEnv(ParallelEnv):
    """PettingZoo ``ParallelEnv`` for one world of the swarm env."""

    metadata = {"name": "swarmkit_swarm_v0", "render_modes": [], "is_parallelizable": True}
    render_mode = None

    def __init__(self, env: Simulation | SwarmVecEnv) -> None:
        env = env.sim if isinstance(env, SwarmVecEnv) else env
        if env.n_worlds != 1:
            raise ValueError(
                f"the PettingZoo adapter wraps one world; got env.n_worlds={env.n_worlds}"
            )
        self.env = env
        self.possible_agents = [f"agent_{i}" for i in range(env.n_agents)]
        self.agents: list[str] = []
        self._obs_space = env.observation_space
        self._act_space = env.action_space

    @classmethod
    def from_overrides(cls, overrides: Sequence[str] = ()) -> ParallelSwarmEnv:
        return cls(Simulation(compose([*overrides, "env.n_worlds=1"])))

    def observation_space(self, agent: str) -> gymnasium.spaces.Space:
        return self._obs_space

    def action_space(self, agent: str) -> gymnasium.spaces.Space:
        return self._act_space

    def reset(self, seed: int | None = None, options: dict | None = None):
        obs = self.env.reset(seed)
        self.agents = list(self.possible_agents)
        return {a: obs[i] for i, a in enumerate(self.agents)}, {a: {} for a in self.agents}

    def step(self, actions: dict[str, np.ndarray]):
        env = self.env
        act = np.zeros((env.n_agents, env.action_space.shape[0]), dtype=np.float64)
        for i, a in enumerate(self.possible_agents):
            if a in actions:
                act[i] = actions[a]
        obs, rewards, dones = env.step_arrays(act)
        agents = self.agents
        if len(env.done_worlds):
            reason = int(env.done_reasons[0])
            obs = env.terminal_obs[0]
            term = {a: reason != TIMEOUT for a in agents}
            trunc = {a: reason == TIMEOUT for a in agents}
            infos = {a: {"end_reason": END_REASONS[reason]} for a in agents}
            self.agents = []
        else:
            term = {a: False for a in agents}
            trunc = {a: False for a in agents}
            infos = {a: {} for a in agents}
        observations = {a: np.array(obs[i]) for i, a in enumerate(agents)}
        reward = {a: float(rewards[i]) for i, a in enumerate(agents)}
        return observations, reward, term, trunc, infos

    def state(self) -> np.ndarray:
        return self.env.state[0].ravel().astype(np.float32)

    def render(self) -> None:
        return None

    def close(self) -> None:
        pass

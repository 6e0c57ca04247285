"""The batched swarm simulation: many worlds of several agents each, stepped by Numba kernels.

``Simulation`` owns the arrays of every world and agent and steps them through the
plugins: action -> dynamics -> episode rules -> sensor -> rewards -> resets. It knows no
RL library and no config system: it is built from a plain mapping. The faces that
libraries see (SB3's ``VecEnv`` in :mod:`swarmkit.core.env`, the Gymnasium and PettingZoo
adapters) sit on top of it. Agent ``i`` of the flat index is agent ``i % n_agents`` of
world ``i // n_agents``; a world ends for all its agents at once and starts its next
episode from the reset strategy's choice.
"""

from __future__ import annotations

import dataclasses
import time
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

import numba as nb
import numpy as np
from gymnasium import spaces

from swarmkit.core.episode import RUNNING, episode_kernel
from swarmkit.core.errors import ConfigError, require
from swarmkit.core.history import ObservationHistory
from swarmkit.core.registry import DYNAMICS, RESETS, SENSORS, WORLDS, make_params
from swarmkit.core.reward import StepContext
from swarmkit.core.reward_manager import RewardManager
from swarmkit.core.scene import Scene, split_world_options


@dataclass
class EnvParams:
    """The ``env`` config group: sizes, timing and episode rules."""

    n_worlds: int = 64  # worlds simulated in parallel
    n_agents: int = 4  # agents per world, all driven by one shared policy
    dt: float = 0.02  # control step, s
    max_steps: int = 1500  # episode length limit, steps
    agent_radius: float = 0.3  # radius of the sphere that stands for an agent's body, m
    collision_margin: float = 0.0  # extra radius while training (see Simulation), m
    start_jitter: float = 0.0  # std of the noise added to start positions, m
    uninformed: list[int] = field(
        default_factory=list
    )  # agents (index in a world) without waypoint
    randomize_dynamics: bool = True  # draw per-episode dynamics parameters (drag) at resets
    obs_frames: int = 1  # frames of each agent's observation the policy sees, newest first
    obs_frame_every: int = 1  # steps between two of those frames

    def __post_init__(self) -> None:
        require(self.n_worlds >= 1, "n_worlds", self.n_worlds, "must be at least 1")
        require(self.n_agents >= 1, "n_agents", self.n_agents, "must be at least 1")
        require(self.dt > 0, "dt", self.dt, "must be positive (s)")
        require(self.max_steps >= 1, "max_steps", self.max_steps, "must be at least 1")
        require(self.agent_radius > 0, "agent_radius", self.agent_radius, "must be positive (m)")
        require(
            self.collision_margin >= 0,
            "collision_margin",
            self.collision_margin,
            "must be >= 0 (m); 0 flies the agents at agent_radius",
        )
        require(self.start_jitter >= 0, "start_jitter", self.start_jitter, "must be >= 0 (m)")
        require(
            self.obs_frames >= 1,
            "obs_frames",
            self.obs_frames,
            "must be at least 1 (1: the observation of this step alone)",
        )
        require(
            self.obs_frame_every >= 1,
            "obs_frame_every",
            self.obs_frame_every,
            "must be at least 1 (steps between two stacked frames)",
        )
        bad = [i for i in self.uninformed if not 0 <= i < self.n_agents]
        require(
            not bad,
            "uninformed",
            self.uninformed,
            f"agent indices must lie in 0..{self.n_agents - 1}",
        )


def split_plugin(cfg: Mapping[str, Any] | None, where: str, registry) -> tuple[str, dict]:
    """Split a plugin's config into its registry name and its parameters."""
    if cfg is None or "name" not in cfg:
        raise ConfigError(f"{where}: missing `name`; choose one of {', '.join(registry.names())}")
    params = {k: v for k, v in cfg.items() if k != "name"}
    return str(cfg["name"]), params


def to_plain(cfg: Any) -> dict:
    """A resolved OmegaConf config (or a mapping) as plain Python containers."""
    # OmegaConf is imported only for its own configs: a plain mapping needs no config system.
    if type(cfg).__module__.startswith("omegaconf"):
        from omegaconf import OmegaConf

        return OmegaConf.to_container(cfg, resolve=True)  # type: ignore[return-value]
    return dict(cfg)


class Simulation:
    """A batch of swarm worlds, stepped together.

    Arrays are batched ``(n_worlds, n_agents, ...)``: ``state`` holds every agent's
    dynamics state (the first 13 entries are p, v, q, omega), ``wp_index`` each agent's
    next waypoint, ``steps`` each world's step count in its episode.

    ``collision_radius`` is ``agent_radius + collision_margin``: the sphere every rule of
    the episode sees (collisions, reward clearances, reset and start checks). A margin
    trains a policy to keep a berth wider than its body; ``swarmkit eval`` and ``record``
    zero it unless given, so a policy is tested at the body's radius.
    """

    def __init__(self, cfg: Mapping[str, Any]) -> None:
        cfg = to_plain(cfg)
        self.config = cfg
        self.params: EnvParams = make_params(EnvParams, cfg.get("env", {}), "env")
        p = self.params
        W, A = p.n_worlds, p.n_agents
        self.n_worlds, self.n_agents = W, A
        self.collision_radius = p.agent_radius + p.collision_margin
        radius = self.collision_radius

        name, wparams = split_plugin(cfg.get("world"), "world", WORLDS)
        wparams, layout_params, random_track = split_world_options(wparams)
        self.world = WORLDS.build(name, wparams, "world", agent_radius=radius, n_agents=A)
        name, dparams = split_plugin(cfg.get("dynamics"), "dynamics", DYNAMICS)
        self.dynamics = DYNAMICS.build(name, dparams, "dynamics", dt=p.dt)
        name, sparams = split_plugin(cfg.get("sensor"), "sensor", SENSORS)
        self.sensor = SENSORS.build(name, sparams, "sensor", world=self.world, n_agents=A)
        self.rewards = self._reward_manager(radius)
        name, rparams = split_plugin(cfg.get("reset", {"name": "start"}), "reset", RESETS)
        self.track = self.world.track  # the named track all worlds fly, None when random

        self.seed_value = int(cfg.get("seed", 0))
        self.rng = np.random.default_rng(self.seed_value)
        self.scene = Scene(self.world, layout_params, random_track, W, A, self.rng)
        self.worlds = self.scene.batch
        if self.scene.per_world and not self.sensor.per_world:
            raise ConfigError(
                f"sensor={self.sensor.plugin_name} observes one shared world; "
                f"world.layouts=per_world needs a sensor that reads every world's own "
                f"layout (lidar, full_state)"
            )
        self.sensor.bind(self.worlds)
        if self.track is not None:
            self._check_starts()

        sd = self.dynamics.state_dim
        self.state = np.zeros((W, A, sd))
        self.episode_params = np.zeros((W, A, self.dynamics.n_episode_params))
        self.wp_index = np.zeros((W, A), dtype=np.int64)
        self.steps = np.zeros(W, dtype=np.int64)
        # Episodes started in each world so far: tells a reader that looks only now and
        # then (a teacher labelling every few steps) which worlds began a new one since.
        self.episode_count = np.zeros(W, dtype=np.int64)
        self.informed = np.ones((W, A), dtype=bool)
        self.informed[:, p.uninformed] = False
        self.episode_return = np.zeros((W, A))
        self.episode_start_time = np.full(W, time.time())

        # Each world's track, (W, K, ...): views of the scene's arrays, which resets renew.
        self.wp_position = self.worlds.wp_position
        self.wp_normal = self.worlds.wp_normal
        self.wp_radius = self.worlds.wp_radius
        self.n_waypoints = self.worlds.n_waypoints
        self.max_waypoints = self.scene.max_waypoints

        self.prev_position = np.zeros((W, A, 3))
        self.target = np.zeros((W, A, 3))
        self.target_radius = np.zeros((W, A))
        self.next_target = np.zeros((W, A, 3))
        self.active = np.zeros((W, A), dtype=bool)
        self.passed = np.zeros((W, A), dtype=bool)
        self.pass_point = np.zeros((W, A, 3))
        self.collided = np.zeros((W, A), dtype=np.int8)
        self.collided_any = np.zeros((W, A), dtype=bool)
        self.esdf = np.zeros((W, A))
        self.reason = np.zeros(W, dtype=np.int8)
        self.min_distance = np.zeros(W)
        self.obs = np.zeros((W, A, self.sensor.obs_dim), dtype=np.float32)
        # With a memory, the policy sees its last frames (``history.stacked``), not ``obs``.
        self.history = (
            ObservationHistory(W, A, self.sensor.obs_dim, p.obs_frames, p.obs_frame_every)
            if p.obs_frames > 1
            else None
        )
        self.reward = np.zeros((W, A))
        self._all_worlds = np.arange(W, dtype=np.int64)
        self.ctx = StepContext(
            position=self.state[..., 0:3],
            prev_position=self.prev_position,
            velocity=self.state[..., 3:6],
            quaternion=self.state[..., 6:10],
            omega=self.state[..., 10:13],
            target=self.target,
            target_radius=self.target_radius,
            active=self.active,
            passed=self.passed,
            pass_point=self.pass_point,
            collided=self.collided_any,
            esdf=self.esdf,
            sensor=self.sensor,
            agent_radius=radius,
            dt=p.dt,
        )

        self.reset_strategy = RESETS.build(name, rparams, "reset", env=self)

        self.num_agents = W * A  # agents of all worlds, the flat batch a policy sees
        self.observation_space = spaces.Box(
            -np.inf, np.inf, (p.obs_frames * self.sensor.obs_dim,), np.float32
        )
        self.action_space = spaces.Box(-1.0, 1.0, (self.dynamics.action_dim,), np.float32)
        self._clipped: np.ndarray | None = None
        self._record_done(np.zeros(0, dtype=np.int64))
        self.reset_worlds(np.arange(W))
        self._observe()

    def _reward_manager(self, radius: float) -> RewardManager:
        return RewardManager(
            self.config.get("reward") or {},
            world=self.world,
            sensor=self.sensor,
            n_agents=self.n_agents,
            agent_radius=radius,
            dt=self.params.dt,
        )

    def set_collision_margin(self, margin: float) -> None:
        """Fly on with ``agent_radius + margin`` as the collision sphere of every rule.

        For a margin that changes during training (``train.collision_margin_final``).
        The reward terms are built again for the new radius (a term's clearances derive
        from it); the world's track and the starts were checked at construction, so a
        margin above the one the env was built with is refused.
        """
        margin = float(margin)
        built = self.params.collision_margin
        if not 0.0 <= margin <= built + 1e-12:
            raise ConfigError(
                f"collision margin {margin:g} m: must lie in [0, {built:g}] m, the margin "
                f"this env's world and starts were checked with (env.collision_margin)"
            )
        radius = self.params.agent_radius + margin
        if radius == self.collision_radius:
            return
        self.collision_radius = radius
        self.rewards = self._reward_manager(radius)
        self.ctx = dataclasses.replace(self.ctx, agent_radius=radius)

    @property
    def collision_margin(self) -> float:
        """The margin the episode rules use now, m."""
        return self.collision_radius - self.params.agent_radius

    # -- construction checks -----------------------------------------------------------
    def _check_starts(self) -> None:
        """Refuse starts that put an agent inside (or, with jitter, near) an obstacle."""
        p = self.params
        starts = self.track.starts[: p.n_agents]
        clearance = self.world.sdf(starts)
        margin = self.collision_radius + 3.0 * p.start_jitter
        for i in np.flatnonzero(clearance < margin):
            raise ConfigError(
                f"env: agent {i} would start at {np.round(starts[i], 3).tolist()}, "
                f"{clearance[i]:.3f} m from an obstacle; it needs {margin:.3f} m "
                f"(agent_radius + collision_margin + 3 x start_jitter): move the start or "
                f"lower env.start_jitter"
            )

    # -- episode starts ----------------------------------------------------------------
    def start_positions(self, worlds: np.ndarray) -> np.ndarray:
        """The start positions (n, A, 3) of ``worlds`` with the configured jitter."""
        starts = self.worlds.starts[worlds]
        if self.params.start_jitter > 0:
            n = len(worlds)
            noise = self.rng.normal(0.0, self.params.start_jitter, (n, self.n_agents, 3))
            starts = starts + np.clip(
                noise, -3 * self.params.start_jitter, 3 * self.params.start_jitter
            )
        return np.array(starts)

    def draw_episode_params(self, n: int) -> np.ndarray:
        if self.params.randomize_dynamics:
            flat = self.dynamics.sample_episode_params(self.rng, n * self.n_agents)
        else:
            flat = self.dynamics.default_episode_params(n * self.n_agents)
        return flat.reshape(n, self.n_agents, -1)

    def start_swarms(self, worlds: np.ndarray) -> None:
        """Put ``worlds`` at the track's start (what every reset strategy falls back to)."""
        n = len(worlds)
        if n == 0:
            return
        pos = self.start_positions(worlds).reshape(-1, 3)
        yaw = np.repeat(self.worlds.start_yaw[worlds], self.n_agents)
        self.state[worlds] = self.dynamics.initial_state(pos, yaw).reshape(n, self.n_agents, -1)
        self.wp_index[worlds] = 0

    def reset_worlds(self, worlds: np.ndarray) -> None:
        """Start a new episode in ``worlds`` as the reset strategy decides."""
        worlds = np.asarray(worlds, dtype=np.int64)
        if len(worlds) == 0:
            return
        self.episode_params[worlds] = self.draw_episode_params(len(worlds))
        self.scene.new_episodes(worlds)
        self.reset_strategy.reset(worlds)
        self.steps[worlds] = 0
        self.episode_count[worlds] += 1
        self.episode_return[worlds] = 0.0
        self.episode_start_time[worlds] = time.time()
        self.prev_position[worlds] = self.state[worlds, :, 0:3]

    def _observe(self, worlds: np.ndarray | None = None) -> None:
        """Observe every world, or only ``worlds`` (those just reset)."""
        # Observations point at the waypoint each agent flies to next.
        from swarmkit.core.episode import targets_kernel

        targets_kernel(
            self.wp_position,
            self.wp_radius,
            self.n_waypoints,
            self.wp_index,
            self._all_worlds if worlds is None else worlds,
            self.next_target,
            self.target_radius,
        )
        if worlds is None:
            self.sensor.observe(self.state, self.next_target, self.informed, self.obs, rng=self.rng)
        else:
            self.sensor.observe_worlds(
                worlds, self.state, self.next_target, self.informed, self.obs, rng=self.rng
            )
        if self.history is not None:
            self.history.restart(self.obs, self._all_worlds if worlds is None else worlds)

    @property
    def policy_obs(self) -> np.ndarray:
        """What the policy sees, (W, A, obs_frames * obs_dim): ``obs``, or with
        ``env.obs_frames > 1`` its last frames, newest first."""
        return self.obs if self.history is None else self.history.stacked

    # -- stepping ----------------------------------------------------------------------
    def check_actions(self, actions: np.ndarray) -> np.ndarray:
        """Actions as a contiguous (W, A, action_dim) float64 array in [-1, 1].

        The array is the env's own buffer, overwritten by the next call.

        Values outside [-1, 1] are clipped (SB3's PPO samples unbounded Gaussians and
        clips the same way); NaN or infinite values are refused, naming the agent.
        """
        a = np.asarray(actions)
        if a.dtype != np.float32 and a.dtype != np.float64:
            a = a.astype(np.float64)
        ad = self.dynamics.action_dim
        if a.size != self.num_agents * ad:
            raise ValueError(
                f"actions have shape {a.shape}; expected ({self.num_agents}, {ad}) "
                f"for {self.n_worlds} worlds x {self.n_agents} agents"
            )
        if self._clipped is None:
            self._clipped = np.empty((self.n_worlds, self.n_agents, ad))
        bad = _clip_actions(a.reshape(-1, ad), self._clipped.reshape(-1, ad))
        if bad >= 0:
            raise ValueError(
                f"action of agent {bad} (world {bad // self.n_agents}, agent "
                f"{bad % self.n_agents}) is {a.reshape(-1, ad)[bad].tolist()}; actions must "
                f"be finite (values outside [-1, 1] are clipped)"
            )
        return self._clipped

    def step_arrays(self, actions: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """One step of every world without building SB3's ``infos``.

        Returns the observations (W*A, obs_frames * obs_dim) float32 (for finished
        worlds, the first of the next episode), rewards (W*A,) and dones (W*A,). The
        finished worlds, their end reasons and terminal observations are in
        ``self.done_worlds``, ``self.done_reasons`` and ``self.terminal_obs``.
        """
        a = self.check_actions(actions)
        W, A = self.n_worlds, self.n_agents
        _save_positions(self.state, self.prev_position)
        self.dynamics.step(
            self.state.reshape(W * A, -1),
            a.reshape(W * A, -1),
            self.episode_params.reshape(W * A, -1),
        )
        b = self.worlds
        episode_kernel(
            self.state,
            self.prev_position,
            b.wp_position,
            b.wp_normal,
            b.wp_radius,
            b.n_waypoints,
            self.wp_index,
            b.layout,
            b.packed,
            b.zspan,
            b.columns,
            b.max_radius,
            b.grids,
            b.grid_origin,
            b.grid_spacing,
            b.bounds_lo,
            b.bounds_hi,
            self.collision_radius,
            self.steps,
            self.params.max_steps,
            self.target,
            self.target_radius,
            self.active,
            self.passed,
            self.pass_point,
            self.collided,
            self.esdf,
            self.next_target,
            self.reason,
            self.min_distance,
        )
        np.not_equal(self.collided, 0, out=self.collided_any)
        self.sensor.observe(self.state, self.next_target, self.informed, self.obs, rng=self.rng)
        if self.history is not None:
            self.history.push(self.obs)
        self.rewards.compute(self.ctx, self.reward)
        self.episode_return += self.reward
        self.reset_strategy.after_step(self.passed, self.reason)

        done_worlds = np.flatnonzero(self.reason != RUNNING)
        self._record_done(done_worlds)
        if len(done_worlds):
            self.reset_worlds(done_worlds)
            self._observe(done_worlds)
        dones = np.zeros((W, A), dtype=bool)
        dones[done_worlds] = True
        return (
            self.policy_obs.reshape(W * A, -1),
            self.reward.reshape(-1).astype(np.float32),
            dones.reshape(-1),
        )

    def _record_done(self, done_worlds: np.ndarray) -> None:
        """Keep what finished worlds looked like before their reset (for infos, evaluation)."""
        self.done_worlds = done_worlds
        self.done_reasons = self.reason[done_worlds].copy()
        self.terminal_obs = self.policy_obs[done_worlds].copy()
        self.terminal_state = self.state[done_worlds].copy()
        self.done_steps = self.steps[done_worlds].copy()
        self.done_returns = self.episode_return[done_worlds].copy()
        self.done_waypoints = self.wp_index[done_worlds].copy()
        self.done_collided = self.collided[done_worlds].copy()

    def reset(self, seed: int | None = None) -> np.ndarray:
        """Start a new episode in every world; with ``seed``, reseed the generator first.

        Returns the observations (num_agents, obs_dim) float32, a copy.
        """
        if seed is not None:
            self.seed_value = int(seed)
            self.rng = np.random.default_rng(self.seed_value)
            self.scene.reseed(self.rng)
            self.reset_strategy.clear()
        self.scene.restart()
        self.reset_worlds(np.arange(self.n_worlds))
        self._observe()
        return self.policy_obs.reshape(self.num_agents, -1).copy()

    # -- conveniences ------------------------------------------------------------------
    @property
    def positions(self) -> np.ndarray:
        return self.state[..., 0:3]

    @property
    def velocities(self) -> np.ndarray:
        return self.state[..., 3:6]

    def reward_term_values(self) -> dict[str, np.ndarray]:
        """The weighted value of each reward term in the last step, (W, A) each."""
        return self.rewards.last_terms()


@nb.njit(cache=True)
def _clip_actions(actions, out):
    """Copy ``actions`` (n, d) into ``out`` as float64 clipped to [-1, 1], in one pass.

    Returns the first row holding NaN or inf, or -1 when every value is finite.
    """
    for i in range(actions.shape[0]):
        for j in range(actions.shape[1]):
            v = float(actions[i, j])
            if not np.isfinite(v):
                return i
            out[i, j] = min(max(v, -1.0), 1.0)
    return -1


@nb.njit(cache=True, parallel=True)
def _save_positions(state, out):
    """``out[:] = state[..., 0:3]``, in parallel (NumPy's strided copy takes twice as long)."""
    for w in nb.prange(state.shape[0]):
        for a in range(state.shape[1]):
            out[w, a, 0] = state[w, a, 0]
            out[w, a, 1] = state[w, a, 1]
            out[w, a, 2] = state[w, a, 2]

"""``swarmkit bench [--quick] [out=bench.json] [overrides]``: how fast this machine runs swarmkit.

Measures simulation throughput per sensor, swarm size and thread count, the kernels
inside it, JIT compile and cache-load times, PPO end to end, memory per agent and the
machine itself; prints one table with the targets beside the numbers and writes
``bench.json``. Timings are the best of several repeats, each with the load average.
"""

from __future__ import annotations

import json
import os
import platform
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from importlib import metadata
from pathlib import Path
from typing import Any

import numpy as np
from stable_baselines3.common.vec_env import VecEnv, VecEnvWrapper

from swarmkit.core.errors import ConfigError
from swarmkit.core.files import write_json

SENSORS = ("full_state", "lidar")
N_AGENTS = 4  # agents per world in every simulated case
# The case every simulation measurement composes; the user's overrides come after it.
SIM_OVERRIDES = ("world=random_columns", "dynamics=quadrotor", f"env.n_agents={N_AGENTS}")
PPO_EXPERIMENT = "+experiment=quickstart"
PPO_ALGOS = ("ppo", "ppo_thesis")
# The per-world cases: every world its own layout, fresh at every reset, on the shared
# world's track and on random tracks of its own; beside them the shared world, and the
# shared layout under the same random tracks.
PER_WORLD_LAYOUTS = ("world.layouts=per_world", "world.regenerate_every=1")
PER_WORLD = (*PER_WORLD_LAYOUTS, "world.track=random")
WORLD_WARMUP_STEPS = 50
WORLD_CASES = {
    "shared": (),
    "per_world": PER_WORLD_LAYOUTS,
    "shared layout, random tracks": ("world.track=random",),
    "per_world, random tracks": PER_WORLD,
}


@dataclass(frozen=True)
class Plan:
    """What one run measures; ``--quick`` trades sizes, repeats and rollouts for time."""

    quick: bool
    sizes: tuple[int, ...]  # agents in total, n_worlds = size / N_AGENTS
    threads: tuple[int, ...]  # Numba thread counts
    repeats: int  # timed repeats per measurement; the best counts
    min_time: float  # s, shortest timed stretch of one repeat
    ppo_algos: tuple[str, ...]
    ppo_rollouts: int
    cold_jit: bool  # compile every kernel into an empty cache (tens of seconds)
    world_agents: int  # agents in total of the per-world comparison (N_AGENTS a world)

    @classmethod
    def make(cls, quick: bool) -> Plan:
        import numba

        threads = tuple(t for t in (1, 2) if t <= numba.config.NUMBA_NUM_THREADS)
        if quick:
            return cls(True, (256, 4096), threads, 2, 0.15, ("ppo",), 1, False, 1024)
        return cls(False, (256, 4096, 16384), threads, 5, 0.4, PPO_ALGOS, 2, True, 16384)


@dataclass(frozen=True)
class Target:
    """A goal for one measurement: ``value >= goal`` (``at_least``) or ``value < goal``."""

    label: str
    goal: float
    unit: str
    at_least: bool

    def verdict(self, value: float | None) -> str:
        if value is None:
            return "not measured"
        met = value >= self.goal if self.at_least else value < self.goal
        if met:
            return "met"
        short = (
            (self.goal - value) / self.goal if self.at_least else (value - self.goal) / self.goal
        )
        # One decimal below 10%, so a near miss does not read "missed by 0%".
        return (
            f"missed by {100.0 * short:.1f}%" if short < 0.1 else f"missed by {100.0 * short:.0f}%"
        )


TARGET_FULL_STATE = Target("full-state sim, 2 threads, 16384 agents", 5e6, "agent-steps/s", True)
TARGET_LIDAR = Target("LiDAR sim (60 rays, 6 sectors), 2 threads", 1e6, "agent-steps/s", True)
TARGET_ENV_SHARE = Target("env share of PPO wall time (quickstart, algo=ppo)", 0.10, "", False)
TARGET_MEMORY = Target("memory per agent besides the world grid", 1024.0, "B", False)
TARGET_PER_WORLD = Target(
    "LiDAR step with per-world layouts fresh at every reset / shared world", 0.85, "x", True
)


@dataclass
class Report:
    """Everything ``bench.json`` holds, filled section by section."""

    quick: bool
    overrides: list[str]
    machine: dict[str, Any] = field(default_factory=dict)
    simulation: list[dict[str, Any]] = field(default_factory=list)
    kernels: list[dict[str, Any]] = field(default_factory=list)
    jit: dict[str, Any] = field(default_factory=dict)
    ppo: list[dict[str, Any]] = field(default_factory=list)
    memory: list[dict[str, Any]] = field(default_factory=list)
    worlds: dict[str, Any] = field(default_factory=dict)
    targets: list[dict[str, Any]] = field(default_factory=list)


def load() -> float:
    """The 1-minute load average, stored beside every timing (0 where unknown)."""
    try:
        return round(os.getloadavg()[0], 2)
    except OSError:
        return 0.0


def best_rate(fn: Callable[[], int], repeats: int, min_time: float) -> dict[str, Any]:
    """Best rate (units per s) of ``fn`` (returns the units it did) over timed repeats.

    Each repeat calls ``fn`` at least 3 times and for at least ``min_time`` seconds, so a
    fast case is not dominated by the clock's resolution.
    """
    rates, loads = [], []
    for _ in range(repeats):
        loads.append(load())
        done, calls = 0, 0
        t0 = time.perf_counter()
        while True:
            done += fn()
            calls += 1
            elapsed = time.perf_counter() - t0
            if calls >= 3 and elapsed >= min_time:
                break
        rates.append(done / elapsed)
    return {
        "best": max(rates),
        "median": float(np.median(rates)),
        "repeats": repeats,
        "load": max(loads),
    }


# -- simulation ----------------------------------------------------------------------


def sim_config(sensor: str, total: int, overrides: Sequence[str]) -> dict[str, Any]:
    from swarmkit.core.config import compose
    from swarmkit.core.env import to_plain

    n_worlds = max(total // N_AGENTS, 1)
    return to_plain(
        compose([f"sensor={sensor}", *SIM_OVERRIDES, f"env.n_worlds={n_worlds}", *overrides])
    )


def bench_simulation(plan: Plan, overrides: Sequence[str], report: Report) -> None:
    """Agent-steps per second of whole env steps, and of the dynamics and sensor alone.

    Actions are uniform in [-1, 1], so quadrotors crash and worlds reset often: resets
    are part of the step. Kernels compile (or load from the cache) before timing.
    """
    import numba

    from swarmkit.core.env import SwarmVecEnv

    saved_threads = numba.get_num_threads()
    for sensor in SENSORS:
        for total in plan.sizes:
            try:
                cfg = sim_config(sensor, total, overrides)
            except ConfigError as exc:
                if not overrides:
                    raise
                # An override for one sensor's parameters cannot apply to the other.
                report.simulation.append({"sensor": sensor, "agents": total, "skipped": str(exc)})
                continue
            env = SwarmVecEnv(cfg)
            rng = np.random.default_rng(0)
            # Pre-drawn, so the timing holds the env's work and not the generator's.
            actions = [
                rng.uniform(-1.0, 1.0, (env.num_envs, env.action_space.shape[0])) for _ in range(8)
            ]
            for threads in plan.threads:
                numba.set_num_threads(threads)
                report.simulation.append(_time_env(env, actions, sensor, total, threads, plan))
                report.kernels.extend(_time_kernels(env, actions[0], sensor, total, threads, plan))
    numba.set_num_threads(saved_threads)


def _time_env(
    env: Any, actions: list[np.ndarray], sensor: str, total: int, threads: int, plan: Plan
) -> dict[str, Any]:
    count = {"steps": 0, "resets": 0}

    def step() -> int:
        env.step_arrays(actions[count["steps"] % len(actions)])
        count["steps"] += 1
        count["resets"] += len(env.done_worlds)
        return env.num_envs

    for _ in range(3):  # first calls compile or load kernels for this thread count
        step()
    count.update(steps=0, resets=0)
    rate = best_rate(step, plan.repeats, plan.min_time)
    rays = getattr(env.sensor.params, "n_rays", None)
    return {
        "sensor": sensor,
        "agents": env.num_envs,
        "n_worlds": env.n_worlds,
        "threads": threads,
        "agent_steps_per_s": rate["best"],
        "median": rate["median"],
        "repeats": rate["repeats"],
        "load": rate["load"],
        "world_resets_per_step": count["resets"] / max(count["steps"], 1),
        "n_rays": rays,
        "n_sectors": getattr(env.sensor.params, "n_sectors", None),
    }


def _time_kernels(
    env: Any, action: np.ndarray, sensor: str, total: int, threads: int, plan: Plan
) -> list[dict[str, Any]]:
    """The dynamics step and the sensor alone, from a frozen state (no resets)."""
    W, A = env.n_worlds, env.n_agents
    start = env.state.copy()
    flat = env.state.reshape(W * A, -1)
    act = np.ascontiguousarray(action, dtype=np.float64)
    params = env.episode_params.reshape(W * A, -1)
    n = env.num_envs

    def dynamics() -> int:
        env.dynamics.step(flat, act, params)
        return n

    def observe() -> int:
        env.sensor.observe(env.state, env.next_target, env.informed, env.obs, rng=env.rng)
        return n

    rows = []
    for name, fn in (
        (f"dynamics {env.dynamics.plugin_name}", dynamics),
        (f"sensor {sensor}", observe),
    ):
        fn()
        rate = best_rate(fn, plan.repeats, plan.min_time)
        # Random actions held for many steps diverge; every kernel sees the start state.
        env.state[:] = start
        rows.append(
            {
                "kernel": name,
                "env": sensor,  # the env (by its sensor) whose state the kernel ran on
                "agents": n,
                "threads": threads,
                "agent_steps_per_s": rate["best"],
                "median": rate["median"],
                "load": rate["load"],
            }
        )
    env.state[:] = start
    return rows


# -- per-world layouts ---------------------------------------------------------------


def bench_worlds(plan: Plan, overrides: Sequence[str], report: Report) -> None:
    """The LiDAR env step with a layout per world, drawn afresh at every reset, beside the
    shared world: on the shared world's track, and on a random track per world and
    episode; the cost of one layout and one track draw; the memory per agent of per-world
    layouts.

    The cases are timed in turns, one repeat of each after the other, so that the load of
    a shared machine weighs on all alike; the best repeat of each counts. Random tracks
    are compared with the shared layout under random tracks too: their starts lie among
    the columns, where every ray has more columns to test than before the area, where
    track 1 starts, and every crash draws a new track.
    """
    import numba

    from swarmkit.core.env import SwarmVecEnv

    threads = max(plan.threads)
    saved_threads = numba.get_num_threads()
    numba.set_num_threads(threads)
    total = plan.world_agents
    envs: dict[str, Any] = {}
    for name, case in WORLD_CASES.items():
        try:
            # The case's own overrides win over the user's: per_world stays per world.
            envs[name] = SwarmVecEnv(sim_config("lidar", total, [*overrides, *case]))
        except ConfigError as exc:
            if not overrides:
                raise
            report.worlds = {"skipped": f"{name}: {exc}"}
            numba.set_num_threads(saved_threads)
            return
    rng = np.random.default_rng(0)
    actions = [rng.uniform(-1.0, 1.0, (total, 4)) for _ in range(8)]
    counts = {name: {"steps": 0, "resets": 0} for name in envs}

    def stepper(name: str) -> Callable[[], int]:
        env, count = envs[name], counts[name]

        def step() -> int:
            env.step_arrays(actions[count["steps"] % len(actions)])
            count["steps"] += 1
            count["resets"] += len(env.done_worlds)
            return env.num_envs

        return step

    steps = {name: stepper(name) for name in envs}
    for name in envs:
        # Compile or load the kernels, and fly on until worlds crash and draw anew: the
        # quadrotors of a fresh start take some 20 steps of random actions to crash.
        for _ in range(WORLD_WARMUP_STEPS):
            steps[name]()
        counts[name].update(steps=0, resets=0)
    rates: dict[str, list[float]] = {name: [] for name in envs}
    loads: list[float] = []
    for _ in range(plan.repeats):
        for name in envs:
            r = best_rate(steps[name], 1, plan.min_time)
            rates[name].append(r["best"])
            loads.append(r["load"])
    cases = {
        name: {
            "agent_steps_per_s": max(rates[name]),
            "median": float(np.median(rates[name])),
            "world_resets_per_step": counts[name]["resets"] / max(counts[name]["steps"], 1),
        }
        for name in envs
    }
    per_world = envs["per_world, random tracks"]
    draws = _time_draws(per_world, plan)
    numba.set_num_threads(saved_threads)
    best = {name: c["agent_steps_per_s"] for name, c in cases.items()}
    report.worlds = {
        "agents": total,
        "n_worlds": per_world.n_worlds,
        "threads": threads,
        "repeats": plan.repeats,
        "load": max(loads),
        "overrides": {name: list(case) for name, case in WORLD_CASES.items()},
        "cases": cases,
        "ratio": best["per_world"] / best["shared"],
        "ratio_random_tracks": best["per_world, random tracks"]
        / best["shared layout, random tracks"],
        "ratio_random_tracks_to_shared": best["per_world, random tracks"] / best["shared"],
        **draws,
        "memory": _memory_row("lidar", sim_config("lidar", 4096, [*overrides, *PER_WORLD])),
    }


def _time_draws(env: Any, plan: Plan) -> dict[str, Any]:
    """Microseconds per layout and per track, from batched draws for every world."""
    scene = env.scene
    worlds = np.arange(env.n_worlds)
    rng = np.random.default_rng(1)

    def timed(draw: Callable[[np.ndarray], None]) -> float:
        best = np.inf
        for _ in range(plan.repeats):
            seeds = rng.integers(0, 1 << 40, size=len(worlds), dtype=np.int64)
            t = time.perf_counter()
            draw(seeds)
            best = min(best, time.perf_counter() - t)
        return 1e6 * best / len(worlds)

    # A fresh layout's track comes first, then the columns around it; a world that keeps
    # its layout (world.regenerate_every > 1) draws its track around the columns.
    return {
        "track_draw_us": timed(lambda s: scene.draw_tracks(worlds, s, around_obstacles=False)),
        "layout_draw_us": timed(lambda s: scene.draw_layouts(worlds, s)),
        "track_draw_around_columns_us": timed(
            lambda s: scene.draw_tracks(worlds, s, around_obstacles=True)
        ),
        "draws": len(worlds),
        "columns_per_layout": float(env.worlds.n_columns.mean()),
    }


# -- JIT -----------------------------------------------------------------------------

# Run in a fresh interpreter: builds a small env per sensor and steps it once, twice
# over; the first round pays compilation or cache loading, the second neither.
_JIT_SCRIPT = """
import json, sys, time
t0 = time.perf_counter()
import numpy as np
from swarmkit.core.env import make_env
t_import = time.perf_counter() - t0
sensors, overrides = json.loads(sys.argv[1]), json.loads(sys.argv[2])
rounds = []
for _ in range(2):
    t = time.perf_counter()
    for s in sensors:
        env = make_env([f"sensor={s}", *overrides])
        env.step_arrays(np.zeros((env.num_envs, env.action_space.shape[0])))
    rounds.append(time.perf_counter() - t)
print(json.dumps({"import_s": t_import, "first_s": rounds[0], "again_s": rounds[1]}))
"""


def bench_jit(plan: Plan, report: Report) -> None:
    """Compile time into an empty Numba cache, and load time from a warm one.

    With ``--quick`` only the load time is taken, from this process's cache, which the
    simulation section has just filled: compiling everything takes tens of seconds.
    """
    if not plan.cold_jit:
        cold = None
        warm = _jit_run(os.environ.get("NUMBA_CACHE_DIR"))
    else:
        with tempfile.TemporaryDirectory(prefix="swarmkit-bench-numba-") as cache:
            cold = _jit_run(cache)
            warm = _jit_run(cache)
    report.jit = {
        "what": "make_env + first step for sensors " + ", ".join(SENSORS),
        "compile_cold_s": None if cold is None else cold["first_s"] - cold["again_s"],
        "load_warm_s": warm["first_s"] - warm["again_s"],
        "import_s": warm["import_s"],
        "rounds": {"cold": cold, "warm": warm},
        "load": load(),
    }
    if cold is None:
        report.jit["compile_cold_note"] = "not measured with --quick"


def _jit_run(cache: str | None) -> dict[str, float]:
    env = dict(os.environ)
    if cache is not None:
        env["NUMBA_CACHE_DIR"] = cache
    overrides = [*SIM_OVERRIDES, "env.n_worlds=4"]
    out = subprocess.run(
        [sys.executable, "-c", _JIT_SCRIPT, json.dumps(list(SENSORS)), json.dumps(overrides)],
        capture_output=True,
        text=True,
        env=env,
        check=False,
    )
    if out.returncode != 0:
        raise RuntimeError(f"JIT benchmark subprocess failed:\n{out.stderr}")
    return json.loads(out.stdout.strip().splitlines()[-1])


# -- PPO -----------------------------------------------------------------------------


class TimedVecEnv(VecEnvWrapper):
    """Accumulates the wall time spent inside the wrapped env's ``reset`` and ``step_wait``."""

    def __init__(self, venv: VecEnv) -> None:
        super().__init__(venv)
        self.seconds = 0.0

    def reset(self) -> Any:
        t = time.perf_counter()
        obs = self.venv.reset()
        self.seconds += time.perf_counter() - t
        return obs

    def step_wait(self) -> Any:
        t = time.perf_counter()
        result = self.venv.step_wait()
        self.seconds += time.perf_counter() - t
        return result


class Stopwatch:
    """Calls ``fn`` and accumulates the wall time it took."""

    def __init__(self, fn: Callable[[], Any]) -> None:
        self.fn = fn
        self.seconds = 0.0

    def __call__(self) -> Any:
        t = time.perf_counter()
        try:
            return self.fn()
        finally:
            self.seconds += time.perf_counter() - t


def bench_ppo(plan: Plan, overrides: Sequence[str], report: Report) -> None:
    """Samples per second of ``PPO.learn`` and where its wall time goes.

    Built as ``swarmkit train`` builds it (normalization, network, PPO settings) but
    without callbacks, so the numbers are the env and PyTorch alone.
    """
    from stable_baselines3 import PPO
    from stable_baselines3.common.vec_env import VecNormalize

    from swarmkit.apps.train import AlgoParams, TrainParams, _ppo_kwargs, set_threads
    from swarmkit.core.config import compose
    from swarmkit.core.env import SwarmVecEnv, to_plain
    from swarmkit.core.registry import make_params

    for algo_name in plan.ppo_algos:
        plain = to_plain(compose([PPO_EXPERIMENT, f"algo={algo_name}", *overrides]))
        algo: AlgoParams = make_params(AlgoParams, plain.get("algo", {}), "algo")
        tp: TrainParams = make_params(TrainParams, plain.get("train", {}), "train")
        set_threads(tp.threads)
        env = SwarmVecEnv(plain)
        timed = TimedVecEnv(env)
        venv = VecNormalize(
            timed, norm_obs=algo.normalize_obs, norm_reward=algo.normalize_reward, gamma=algo.gamma
        )
        model = PPO(
            env=venv,
            seed=int(plain.get("seed", 0)),
            verbose=0,
            **_ppo_kwargs(algo, env.num_envs),
        )
        update = Stopwatch(model.train)
        model.train = update  # type: ignore[method-assign]
        samples = plan.ppo_rollouts * algo.n_steps * env.num_envs
        load0 = load()
        t0 = time.perf_counter()
        model.learn(total_timesteps=samples)
        wall = time.perf_counter() - t0
        env_s, update_s = timed.seconds, update.seconds
        report.ppo.append(
            {
                "algo": algo_name,
                "experiment": PPO_EXPERIMENT.split("=", 1)[1],
                "agents": env.num_envs,
                "rollouts": plan.ppo_rollouts,
                "samples": int(model.num_timesteps),
                "threads": tp.threads,
                "wall_s": wall,
                "samples_per_s": model.num_timesteps / wall,
                "env_s": env_s,
                "update_s": update_s,
                "env_share": env_s / wall,
                # The rest of the rollouts: policy forward passes, normalization, SB3's buffer.
                "update_share": update_s / wall,
                "rollout_other_share": (wall - env_s - update_s) / wall,
                "torch_share": (wall - env_s) / wall,
                "load": max(load0, load()),
            }
        )


# -- memory --------------------------------------------------------------------------


def _root(a: np.ndarray) -> np.ndarray:
    while isinstance(a.base, np.ndarray):
        a = a.base
    return a


def env_arrays(env: Any) -> tuple[dict[str, int], dict[str, int]]:
    """Bytes of every array the env holds besides the world, by owner and attribute.

    Walks the env and the objects it builds (sensor, dynamics, rewards, reset strategy,
    observation history).
    Returns two maps: the arrays whose first or second axis is the world or agent count
    (stacks of per-term values put the term first), which grow with the swarm, and the
    others, whose size does not (a shared checkpoint pool, constant tables). Views are
    counted once, at their first name. The world plugin's own arrays (its grid, track
    and columns) are not counted; each world's track and per-world columns are.
    """
    sizes = {env.n_worlds, env.num_envs}
    owners: list[tuple[str, Any]] = [
        # The arrays of a SwarmVecEnv are its simulation's.
        ("env", getattr(env, "sim", env)),
        ("sensor", env.sensor),
        ("dynamics", env.dynamics),
        ("reset", env.reset_strategy),
        ("rewards", env.rewards),
        # Every world's track, and with per-world layouts its columns (the shared
        # layout's are the world's own, its grid a view of the world's ESDF).
        ("worlds", env.worlds),
        ("scene", env.scene),
    ]
    owners += [(f"reward.{n}", t) for n, t in zip(env.rewards.names, env.rewards.terms)]
    if env.history is not None:  # the frames of a memory (env.obs_frames > 1)
        owners.append(("history", env.history))
    world = {id(_root(a)) for a in vars(env.world).values() if isinstance(a, np.ndarray)}
    world |= {id(_root(env.world.esdf.values))}
    seen: set[int] = set(world)
    growing: dict[str, int] = {}
    fixed: dict[str, int] = {}
    for owner, obj in owners:
        for name, value in vars(obj).items():
            items = value.items() if isinstance(value, dict) else [(None, value)]
            for key, arr in items:
                if not isinstance(arr, np.ndarray) or arr.ndim == 0:
                    continue
                root = _root(arr)
                if id(root) in seen:
                    continue
                seen.add(id(root))
                label = f"{owner}.{name}" + (f"[{key}]" if key is not None else "")
                grows = arr.shape[0] in sizes or (arr.ndim > 1 and arr.shape[1] in sizes)
                (growing if grows else fixed)[label] = root.nbytes
    return growing, fixed


def bench_memory(overrides: Sequence[str], report: Report) -> None:
    """Bytes per agent for each sensor; with checkpoint resets, also for the other layout.

    The default keeps one fixed pool of checkpoints per waypoint for all worlds; the
    thesis kept 8 per world (``reset.shared=false reset.capacity=8``), which grows with
    the swarm and with the number of waypoints.
    """
    for sensor in SENSORS:
        try:
            cfg = sim_config(sensor, 4096, overrides)
        except ConfigError as exc:
            if not overrides:
                raise
            report.memory.append({"sensor": sensor, "skipped": str(exc)})
            continue
        report.memory.append(_memory_row(sensor, cfg))
        reset = cfg["reset"]
        if reset.get("name") == "checkpoint" and reset.get("shared", False):
            other = [*overrides, "reset.shared=false", "reset.capacity=8"]
            report.memory.append(_memory_row(sensor, sim_config(sensor, 4096, other)))


def _memory_row(sensor: str, cfg: dict[str, Any]) -> dict[str, Any]:
    from swarmkit.core.env import SwarmVecEnv

    env = SwarmVecEnv(cfg)
    # One observation fills the sensor's lazily sized buffers.
    env.step_arrays(np.zeros((env.num_envs, env.action_space.shape[0])))
    growing, fixed = env_arrays(env)
    n = env.num_envs
    # Fixed arrays are spread over the agents measured: they are paid once per env.
    by_array = {k: v / n for k, v in growing.items()}
    by_array |= {f"{k} (fixed)": v / n for k, v in fixed.items()}
    reset = env.reset_strategy
    name = reset.plugin_name
    if name == "checkpoint":
        p = reset.params
        name += f", {'one pool' if p.shared else 'per world'}, capacity {p.capacity}"
    return {
        "sensor": sensor,
        "reset": name,
        "layouts": "per_world" if env.worlds.per_world else "shared",
        "agents": n,
        "bytes_per_agent": sum(by_array.values()),
        "growing_bytes_per_agent": sum(growing.values()) / n,
        "fixed_bytes": sum(fixed.values()),
        "by_array": dict(sorted(by_array.items(), key=lambda kv: -kv[1])),
        "world_grid_bytes": env.world.esdf.values.nbytes,
    }


# -- machine -------------------------------------------------------------------------


def _cpu_model() -> str:
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or platform.machine()


def _version(dist: str) -> str | None:
    try:
        return metadata.version(dist)
    except metadata.PackageNotFoundError:
        return None


def machine() -> dict[str, Any]:
    import numba

    try:
        layer = numba.threading_layer()
    except ValueError:  # no parallel kernel has run yet
        layer = None
    return {
        "cpu": _cpu_model(),
        "cores": os.cpu_count(),
        "platform": platform.platform(),
        "python": platform.python_version(),
        "versions": {
            d: _version(d) for d in ("numpy", "numba", "torch", "stable-baselines3", "swarmkit")
        },
        "numba_threading_layer": layer,
        "numba_max_threads": numba.config.NUMBA_NUM_THREADS,
        # Active OpenMP waiting spins for the next parallel region; on a shared machine
        # that spinning competes with the other jobs, so it changes what is measured.
        "omp_wait_policy": os.environ.get("OMP_WAIT_POLICY"),
        "load_average": [round(x, 2) for x in os.getloadavg()],
    }


# -- targets and output --------------------------------------------------------------


def _sim_rate(
    report: Report, sensor: str, threads: int, agents: int | None = None
) -> tuple[float | None, dict | None]:
    rows = [
        r
        for r in report.simulation
        if r.get("sensor") == sensor and r.get("threads") == threads and "skipped" not in r
    ]
    if agents is not None:
        rows = [r for r in rows if r["agents"] == agents]
    if not rows:
        return None, None
    row = max(rows, key=lambda r: r["agents"])
    return row["agent_steps_per_s"], row


def evaluate_targets(report: Report) -> None:
    entries: list[tuple[Target, float | None, str]] = []
    value, _ = _sim_rate(report, "full_state", 2, 16384)
    entries.append((TARGET_FULL_STATE, value, ""))
    value, row = _sim_rate(report, "lidar", 2)
    note = ""
    if row is not None:
        note = f"at {row['agents']} agents, {row['n_rays']} rays, {row['n_sectors']} sectors"
        if (row["n_rays"], row["n_sectors"]) != (60, 6):
            value, note = None, note + " (the target is for 60 rays, 6 sectors)"
    entries.append((TARGET_LIDAR, value, note))
    ppo = [r for r in report.ppo if r["algo"] == "ppo"]
    entries.append((TARGET_ENV_SHARE, ppo[0]["env_share"] if ppo else None, ""))
    for m in report.memory:
        if "skipped" not in m:
            note = f"sensor={m['sensor']}, reset={m['reset']}"
            entries.append((TARGET_MEMORY, m["bytes_per_agent"], note))
    w = report.worlds
    if "ratio" in w:
        note = f"{w['agents']} agents, {w['threads']} threads"
        entries.append((TARGET_PER_WORLD, w["ratio"], note))
    report.targets = [
        {
            "target": t.label + (f" [{note}]" if note else ""),
            "goal": t.goal,
            "unit": t.unit,
            "at_least": t.at_least,
            "value": v,
            "verdict": t.verdict(v),
        }
        for t, v, note in entries
    ]


def _si(x: float | None, unit: str = "") -> str:
    if x is None:
        return "-"
    for scale, prefix in ((1e9, "G"), (1e6, "M"), (1e3, "k")):
        if abs(x) >= scale:
            return f"{x / scale:.2f}{prefix} {unit}".rstrip()
    return f"{x:.3g} {unit}".rstrip()


def _rate_table(report: Report, threads: tuple[int, ...]) -> Any:
    """Agent-steps/s per case and size, one column per thread count, with the load."""
    from rich.markup import escape
    from rich.table import Table

    table = Table(title=escape("simulation [agent-steps/s], best of repeats"))
    table.add_column("case")
    table.add_column("agents", justify="right")
    for t in threads:
        table.add_column(f"{t} thread{'s' if t > 1 else ''}", justify="right")
    table.add_column("load", justify="right")
    cases: dict[tuple[str, int], dict[int, dict]] = {}
    for r in report.simulation:
        key = (f"env step, sensor={r['sensor']}", r["agents"])
        cases.setdefault(key, {})[r.get("threads", 0)] = r
    # Kernel rows sit under the env step of the same sensor and size.
    rows: list[tuple[str, int, dict[int, dict]]] = []
    for (case, agents), by_threads in cases.items():
        rows.append((case, agents, by_threads))
        sensor = case.split("=", 1)[1]
        for name in ("dynamics", f"sensor {sensor}"):
            ks = [
                k
                for k in report.kernels
                if k["agents"] == agents and k["kernel"].startswith(name) and k["env"] == sensor
            ]
            if ks:
                rows.append((f"  kernel {ks[0]['kernel']}", agents, {k["threads"]: k for k in ks}))
    for case, agents, by_threads in rows:
        if 0 in by_threads:  # skipped
            table.add_row(escape(case), str(agents), *["skipped"] * len(threads), "")
            continue
        cells = [
            _si(by_threads[t]["agent_steps_per_s"]) if t in by_threads else "-" for t in threads
        ]
        load = max(r["load"] for r in by_threads.values())
        table.add_row(escape(case), str(agents), *cells, f"{load:.1f}")
    return table


def _worlds_table(w: dict[str, Any]) -> Any:
    """The per-world comparison: step rates side by side, draw costs and memory."""
    from rich.markup import escape
    from rich.table import Table

    if "skipped" in w:
        table = Table(title="per-world layouts")
        table.add_column("skipped")
        table.add_row(escape(w["skipped"]))
        return table
    title = (
        f"per-world layouts: LiDAR env step, {w['agents']} agents ({w['n_worlds']} worlds), "
        f"{w['threads']} threads, best of {w['repeats']} in turns"
    )
    table = Table(title=escape(title))
    table.add_column("measurement")
    table.add_column("value", justify="right")
    for name, c in w["cases"].items():
        what = f"{name} [agent-steps/s] ({c['world_resets_per_step']:.0f} world resets/step)"
        table.add_row(escape(what), _si(c["agent_steps_per_s"]))
    table.add_row("per_world / shared (track 1)", f"{w['ratio']:.2f}x")
    table.add_row("per_world / shared layout, both on random tracks",
                  f"{w['ratio_random_tracks']:.2f}x")  # fmt: skip
    table.add_row("per_world on random tracks / shared on track 1",
                  f"{w['ratio_random_tracks_to_shared']:.2f}x")  # fmt: skip
    table.add_row(
        escape(f"one layout draw ({w['columns_per_layout']:.0f} columns) [us]"),
        f"{w['layout_draw_us']:.1f}",
    )
    table.add_row(escape("one track draw, before its layout [us]"), f"{w['track_draw_us']:.1f}")
    table.add_row(
        escape("one track draw around a kept layout's columns [us]"),
        f"{w['track_draw_around_columns_us']:.1f}",
    )
    m = w["memory"]
    columns = m["by_array"].get("worlds.columns", 0.0)
    table.add_row(
        escape(f"memory per agent, per_world [B] (of which the columns {columns:.0f})"),
        f"{m['bytes_per_agent']:.0f}",
    )
    table.add_row("load (1-minute average)", f"{w['load']:.1f}")
    return table


def print_report(report: Report) -> None:
    from rich.console import Console
    from rich.markup import escape
    from rich.table import Table

    console = Console(width=max(Console().width, 110))
    m = report.machine
    console.print(
        f"swarmkit bench{' --quick' if report.quick else ''}: {m['cpu']}, {m['cores']} cores, "
        f"numpy {m['versions']['numpy']}, numba {m['versions']['numba']} "
        f"({m['numba_threading_layer']} threads), torch {m['versions']['torch']}, "
        f"stable-baselines3 {m['versions']['stable-baselines3']}",
        highlight=False,
    )
    threads = tuple(sorted({r["threads"] for r in report.simulation if "threads" in r}))
    console.print(_rate_table(report, threads))

    table = Table(title="JIT, PPO and memory")
    table.add_column("measurement")
    table.add_column("value", justify="right")
    table.add_column("load", justify="right")
    j = report.jit
    if j:
        cold = j.get("compile_cold_s")
        load = f"{j['load']:.1f}"
        table.add_row(
            escape("JIT compile, empty cache [s]"), "-" if cold is None else f"{cold:.1f}", load
        )
        table.add_row(escape("JIT load, warm cache [s]"), f"{j['load_warm_s']:.2f}", load)
        table.add_row(escape("import swarmkit.core.env [s]"), f"{j['import_s']:.2f}", load)
    for r in report.ppo:
        what = (
            f"PPO {r['experiment']} algo={r['algo']}, {r['agents']} agents, {r['rollouts']} roll."
        )
        table.add_row(escape(f"{what} [samples/s]"), _si(r["samples_per_s"]), f"{r['load']:.1f}")
        table.add_row(
            "  share of wall time: env / update / rest of rollout",
            f"{100 * r['env_share']:.1f}% / {100 * r['update_share']:.1f}% / "
            f"{100 * r['rollout_other_share']:.1f}%",
            "",
        )
    for r in report.memory:
        if "skipped" in r:
            table.add_row(escape(f"memory, sensor={r['sensor']}"), "skipped", "")
            continue
        top = ", ".join(f"{k} {v:.0f}" for k, v in list(r["by_array"].items())[:3])
        table.add_row(
            escape(f"memory per agent [B], sensor={r['sensor']}, reset={r['reset']}"),
            f"{r['bytes_per_agent']:.0f}",
            "",
        )
        table.add_row(escape(f"  largest: {top}"), "", "")
        table.add_row(
            escape(
                f"  of which fixed, paid once per env: {r['fixed_bytes'] / 1024:.0f} KiB "
                f"over {r['agents']} agents"
            ),
            "",
            "",
        )
    console.print(table)
    if report.worlds:
        console.print(_worlds_table(report.worlds))

    targets = Table(title="targets")
    for col in ("target", "goal", "measured", "verdict"):
        targets.add_column(col)
    for t in report.targets:
        sign = ">=" if t["at_least"] else "<"
        if t["unit"]:
            goal, value = _si(t["goal"], t["unit"]), _si(t["value"], t["unit"])
        else:
            goal = f"{100 * t['goal']:.0f}%"
            value = "-" if t["value"] is None else f"{100 * t['value']:.1f}%"
        targets.add_row(escape(t["target"]), f"{sign} {goal}", value, escape(t["verdict"]))
    console.print(targets)
    repeats = report.simulation[0].get("repeats", "?") if report.simulation else "?"
    print(
        f"Timings are the best of {repeats} repeats; 'load' is the 1-minute load average "
        f"on {m['cores']} cores while they ran: above the core count, other jobs share the "
        "CPUs and every rate is lower than on an idle machine."
    )
    if m["numba_threading_layer"] == "omp" and not m["omp_wait_policy"]:
        print(
            "OpenMP threads spin between parallel regions (OMP_WAIT_POLICY unset): on a "
            "shared machine that spinning takes CPU from the other jobs and from PyTorch, "
            "and multi-thread rates collapse; compare with OMP_WAIT_POLICY=PASSIVE."
        )


# -- the command -------------------------------------------------------------------


def parse_args(args: Sequence[str]) -> tuple[bool, Path, list[str]]:
    """``--quick``, ``out=PATH`` and the Hydra overrides for every composed config."""
    quick, out, overrides = False, Path("bench.json"), []
    for a in args:
        if a == "--quick":
            quick = True
        elif a.startswith("out="):
            out = Path(a.split("=", 1)[1]).expanduser()
        elif a.startswith("-"):
            raise ConfigError(f"bench: unknown flag {a!r}; allowed: --quick, out=PATH, overrides")
        else:
            overrides.append(a)
    if out.is_dir():
        out = out / "bench.json"
    return quick, out, overrides


def bench_command(args: list[str]) -> int:
    """``swarmkit bench [--quick] [out=bench.json] [overrides]``.

    The overrides go into every composed config after the bench's own (sensor, world,
    sizes), so ``world.n_columns=200`` or ``dynamics.substeps=4`` change what is timed.
    The bench composes many configs and writes one file, so it runs without a Hydra
    output folder.
    """
    from swarmkit.core.config import compose

    quick, out, overrides = parse_args(args)
    compose(overrides)  # a wrong override fails here, in one line, before any timing
    plan = Plan.make(quick)
    report = Report(quick=quick, overrides=overrides)
    t0 = time.perf_counter()
    bench_simulation(plan, overrides, report)
    bench_jit(plan, report)
    bench_worlds(plan, overrides, report)
    bench_ppo(plan, overrides, report)
    bench_memory(overrides, report)
    report.machine = machine()
    evaluate_targets(report)
    data = {"bench_seconds": time.perf_counter() - t0, **vars(report)}
    out.parent.mkdir(parents=True, exist_ok=True)
    write_json(out, data)
    print_report(report)
    print(f"wrote {out}")
    return 0

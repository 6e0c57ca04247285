"""Where one env step spends its time: nanoseconds per agent-step of each stage.

``python benchmarks/step_profile.py --sensor full_state --agents 16384 --threads 2
[overrides ...]`` steps the env with random actions (so worlds crash and reset often, as
in ``swarmkit bench``) and times every stage of ``SwarmVecEnv.step_arrays`` by wrapping
it: the action check, dynamics, episode kernel, sensor, reward terms, reset strategy,
the bookkeeping of finished worlds, resets and the layout and track draws inside them
(``world.layouts=per_world``, ``world.track=random``), and with ``env.obs_frames > 1``
the observation history. What no stage accounts for is the
NumPy glue between them. Wrapping adds a few hundred nanoseconds per stage and step, nothing per
agent.
"""

from __future__ import annotations

import argparse
import time
from collections import defaultdict

import numpy as np


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--sensor", default="full_state", help="full_state or lidar")
    parser.add_argument("--agents", type=int, default=16384, help="agents in total, 4 a world")
    parser.add_argument("--threads", type=int, default=1, help="Numba threads")
    parser.add_argument("--steps", type=int, default=200, help="timed steps")
    parser.add_argument("overrides", nargs="*", help="Hydra overrides, e.g. world=forest")
    args = parser.parse_args()

    import numba

    import swarmkit.core.simulation as sim_module
    from swarmkit.apps.bench import sim_config
    from swarmkit.core.env import SwarmVecEnv

    numba.set_num_threads(args.threads)
    env = SwarmVecEnv(sim_config(args.sensor, args.agents, args.overrides))
    sim = env.sim
    spent: dict[str, float] = defaultdict(float)
    # Time spent in the stages called from inside the running stage: a stage's own time
    # excludes it (the draws inside a reset), so the stages add up to the step.
    inner_time: list[float] = []

    def timed(owner, name: str, label: str) -> None:
        inner = getattr(owner, name)

        def wrapper(*a, **k):
            inner_time.append(0.0)
            t0 = time.perf_counter()
            try:
                return inner(*a, **k)
            finally:
                took = time.perf_counter() - t0
                spent[label] += took - inner_time.pop()
                if inner_time:
                    inner_time[-1] += took

        setattr(owner, name, wrapper)

    # The simulation looks these up on itself and its module at every step.
    timed(sim, "check_actions", "check actions")
    timed(sim.dynamics, "step", "dynamics")
    timed(sim_module, "episode_kernel", "episode kernel")
    timed(sim.sensor, "observe", "sensor (incl. after resets)")
    timed(sim.rewards, "compute", "rewards")
    timed(sim.reset_strategy, "after_step", "reset strategy, after step")
    timed(sim, "_record_done", "finished worlds' records")
    timed(sim, "reset_worlds", "resets, besides the draws")
    timed(sim.scene, "new_episodes", "layout and track draws")
    if sim.history is not None:  # env.obs_frames > 1
        timed(sim.history, "push", "observation history, push")
        timed(sim.history, "restart", "observation history, restarts")

    rng = np.random.default_rng(0)
    actions = rng.uniform(-1, 1, (env.num_envs, env.action_space.shape[0])).astype(np.float32)
    for _ in range(20):  # compile and warm up
        sim.step_arrays(actions)
    spent.clear()
    t0 = time.perf_counter()
    for _ in range(args.steps):
        sim.step_arrays(actions)
    total = time.perf_counter() - t0
    per = 1e9 / (args.steps * env.num_envs)  # ns per agent-step per second spent
    print(
        f"sensor={args.sensor}, {env.num_envs} agents, {args.threads} thread(s): "
        f"{total * per:.0f} ns/agent-step = {env.num_envs * args.steps / total / 1e6:.2f}M "
        f"agent-steps/s"
    )
    for label, seconds in spent.items():
        print(f"  {label:30s} {seconds * per:7.1f} ns  {100 * seconds / total:5.1f}%")
    rest = total - sum(spent.values())
    print(f"  {'NumPy glue':30s} {rest * per:7.1f} ns  {100 * rest / total:5.1f}%")


if __name__ == "__main__":
    main()

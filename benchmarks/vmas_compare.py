"""Agent-steps per second of VMAS's ``navigation`` scenario beside swarmkit's LiDAR env.

Both run on the CPU with the same number of agents (4 per world) and threads, random
actions, in one process: ``python benchmarks/vmas_compare.py --agents 4096``. VMAS's
agents are 2D discs whose LiDAR sees the other agents; swarmkit's are quadrotors whose
LiDAR (60 rays, exact ray-cylinder hits) sees the columns. Needs ``pip install swarmkit[vmas]``.
"""

from __future__ import annotations

import argparse
import os
from typing import Any

import numpy as np

AGENTS_PER_WORLD = 4


def time_swarmkit(agents: int, repeats: int, min_time: float) -> dict[str, Any]:
    from swarmkit.apps.bench import best_rate
    from swarmkit.core.env import make_env

    env = make_env(
        [
            "sensor=lidar",
            "world=random_columns",
            "dynamics=quadrotor",
            f"env.n_agents={AGENTS_PER_WORLD}",
            f"env.n_worlds={agents // AGENTS_PER_WORLD}",
        ]
    )
    rng = np.random.default_rng(0)
    actions = [rng.uniform(-1.0, 1.0, (env.num_envs, 4)) for _ in range(8)]
    count = [0]

    def step() -> int:
        env.step_arrays(actions[count[0] % len(actions)])  # resets included
        count[0] += 1
        return env.num_envs

    for _ in range(3):
        step()
    rays = env.sensor.params.n_rays
    return {"rate": best_rate(step, repeats, min_time), "what": f"lidar, {rays} rays"}


def time_vmas(agents: int, rays: int, repeats: int, min_time: float) -> dict[str, Any]:
    import torch
    import vmas

    from swarmkit.apps.bench import best_rate

    n_envs = agents // AGENTS_PER_WORLD
    env = vmas.make_env(
        "navigation",
        num_envs=n_envs,
        device="cpu",
        continuous_actions=True,
        seed=0,
        n_agents=AGENTS_PER_WORLD,
        n_lidar_rays=rays,
    )
    env.reset()
    gen = torch.Generator().manual_seed(0)
    shape = (n_envs, env.agents[0].action_size)
    batches = [[2.0 * torch.rand(shape, generator=gen) - 1.0 for _ in env.agents] for _ in range(8)]
    count = [0]

    # Random actions rarely bring every agent to its goal, so VMAS's episodes do not end
    # here; its resets (reset_at, one env at a time) would only slow it down.
    def step() -> int:
        env.step(batches[count[0] % len(batches)])
        count[0] += 1
        return agents

    for _ in range(3):
        step()
    return {"rate": best_rate(step, repeats, min_time), "what": f"navigation, {rays} rays"}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--agents", type=int, default=4096, help="agents in total")
    parser.add_argument("--threads", type=int, default=2, help="torch and Numba threads")
    parser.add_argument("--rays", type=int, nargs="+", default=[12, 60], help="VMAS LiDAR rays")
    parser.add_argument("--repeats", type=int, default=5, help="timed repeats; the best counts")
    parser.add_argument("--min-time", type=float, default=0.5, help="s, per repeat")
    args = parser.parse_args()

    from swarmkit.apps.train import set_threads

    set_threads(args.threads)
    sk = time_swarmkit(args.agents, args.repeats, args.min_time)
    rows = [("swarmkit", sk)]
    for rays in args.rays:
        rows.append(("vmas", time_vmas(args.agents, rays, args.repeats, args.min_time)))
    print(
        f"{args.agents} agents ({AGENTS_PER_WORLD} per world), {args.threads} threads, "
        f"load average {os.getloadavg()[0]:.2f} on {os.cpu_count()} cores"
    )
    print(f"{'simulator':<10} {'scenario':<22} {'agent-steps/s':>14} {'load':>6}")
    for name, r in rows:
        rate = r["rate"]
        print(f"{name:<10} {r['what']:<22} {rate['best']:>14,.0f} {rate['load']:>6.2f}")
    for _, r in rows[1:]:
        ratio = sk["rate"]["best"] / r["rate"]["best"]
        print(f"swarmkit / vmas ({r['what']}): {ratio:.1f}x")


if __name__ == "__main__":
    main()

"""Memory of a long run: steps the LiDAR env for a while and reports its RSS as it goes.

``NUMBA_NUM_THREADS=1 python benchmarks/soak.py --minutes 30 [--interval 60] [overrides]``
builds the LiDAR env (``sensor=lidar`` in ``random_columns``, ``--worlds`` x 4 agents),
steps it through SB3's ``VecEnv.step`` with random actions (half the worlds fly hover
plus noise and live long, the others flail and crash: thousands of resets) and calls the
full ``reset`` every ``--reset-every`` steps. Every ``--interval`` seconds it prints one
line ``t=<s> s rss=<MB> MB agent_steps=<n> episodes=<n> rate=<agent-steps/s>``; at the
end ``growth=<%> % ...``: the RSS growth from the first report (one interval after the
kernels are compiled and warm) to the last. It exits with 1 when that exceeds
``--max-growth``, with 2 when the run was too short for two reports.
"""

from __future__ import annotations

import argparse
import os
import sys
import time

import numpy as np

LIDAR = ("sensor=lidar", "reward.obstacle_avoidance.variant=lidar", "world=random_columns")


def rss_mb() -> float:
    """Resident set size of this process, MB (1e6 bytes)."""
    try:
        with open("/proc/self/statm") as f:
            return int(f.read().split()[1]) * os.sysconf("SC_PAGE_SIZE") / 1e6
    except OSError:  # not Linux
        import psutil

        return psutil.Process().memory_info().rss / 1e6


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--minutes", type=float, default=30.0, help="how long to step, min")
    parser.add_argument("--interval", type=float, default=60.0, help="s between RSS reports")
    parser.add_argument("--worlds", type=int, default=64, help="worlds of 4 agents")
    parser.add_argument("--reset-every", type=int, default=5000, help="steps between resets")
    parser.add_argument("--max-growth", type=float, default=2.0, help="allowed RSS growth, %%")
    parser.add_argument("--seed", type=int, default=0, help="seed of the env and the actions")
    parser.add_argument("overrides", nargs="*", help="Hydra overrides, e.g. sensor.tracer=esdf")
    args = parser.parse_args(argv)

    from swarmkit.core.env import make_env

    env = make_env(
        [*LIDAR, f"env.n_worlds={args.worlds}", "env.n_agents=4", f"seed={args.seed}"]
        + args.overrides
    )
    rng = np.random.default_rng(args.seed)
    n, ad = env.num_envs, env.action_space.shape[0]
    hover = np.tile(env.dynamics.hover_action(), (n, 1))
    calm = np.repeat(np.arange(env.n_worlds) % 2 == 0, env.n_agents)[:, None]

    def step() -> np.ndarray:
        noise = rng.uniform(-1.0, 1.0, (n, ad))
        actions = np.where(calm, hover + 0.1 * noise, noise).astype(np.float32)
        return env.step(actions)[2]

    for _ in range(20):  # compile or load every kernel before the clock starts
        step()
    env.seed(args.seed)
    env.reset()

    steps = episodes = 0
    reports: list[float] = []
    start = time.perf_counter()
    end = start + 60.0 * args.minutes
    next_report = start + args.interval
    while True:
        dones = step()
        steps += 1
        episodes += int(dones.sum()) // env.n_agents
        if steps % args.reset_every == 0:
            env.reset()
        now = time.perf_counter()
        if now >= next_report:
            reports.append(rss_mb())
            print(
                f"t={now - start:.0f} s rss={reports[-1]:.2f} MB agent_steps={steps * n} "
                f"episodes={episodes} rate={steps * n / (now - start):.0f}",
                flush=True,
            )
            while next_report <= now:
                next_report += args.interval
        if now >= end:
            break
    if len(reports) < 2:
        print("too short to measure growth: fewer than two reports", file=sys.stderr)
        return 2
    growth = 100.0 * (reports[-1] - reports[0]) / reports[0]
    print(
        f"growth={growth:+.2f} % first={reports[0]:.2f} MB last={reports[-1]:.2f} MB "
        f"max={max(reports):.2f} MB reports={len(reports)}"
    )
    return 1 if growth > args.max_growth else 0


if __name__ == "__main__":
    sys.exit(main())

"""How much the shared world's LiDAR step depends on its layout, beside per-world layouts.

``python benchmarks/shared_seeds.py --agents 16384 --threads 2 --seeds 0 1 2 3 4 5`` times
the LiDAR env step (random actions with resets, as ``swarmkit bench``) of the shared
random-columns world at each layout seed, and of per-world layouts fresh at every reset,
all on track 1, in turns (one repeat of each after the other, the best counts). Beside
each rate it prints the work the column tracer does from track 1's starts: the columns
within the LiDAR's reach, and the rays those columns' angular widths make it test.
"""

from __future__ import annotations

import argparse

import numpy as np


def tracer_work(columns: np.ndarray, points: np.ndarray, n_rays: int, max_range: float):
    """Mean over ``points`` of the columns within reach and of the rays they make the
    tracer test (the same bound of the angular half-width that the tracer uses)."""
    within, rays = [], []
    for p in points:
        d = np.hypot(columns[:, 0] - p[0], columns[:, 1] - p[1])
        near = d < max_range + columns[:, 2]
        x = np.clip(columns[near, 2] / d[near], 0.0, 1.0)
        within.append(int(near.sum()))
        rays.append(float(np.sum(2.0 * x * (1.0 + 0.3 * x * x) / (2.0 * np.pi / n_rays) + 1.0)))
    return float(np.mean(within)), float(np.mean(rays))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--agents", type=int, default=16384, help="agents in total, 4 a world")
    parser.add_argument("--threads", type=int, default=2, help="Numba threads")
    parser.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2, 3, 4, 5])
    parser.add_argument("--repeats", type=int, default=5, help="timed repeats, the best counts")
    args = parser.parse_args()

    import numba

    from swarmkit.apps.bench import WORLD_WARMUP_STEPS, best_rate, sim_config
    from swarmkit.core.env import SwarmVecEnv

    numba.set_num_threads(args.threads)
    cases = {f"shared, world.seed={s}": [f"world.seed={s}"] for s in args.seeds}
    cases["per_world"] = ["world.layouts=per_world", "world.regenerate_every=1"]
    envs = {name: SwarmVecEnv(sim_config("lidar", args.agents, ov)) for name, ov in cases.items()}
    rng = np.random.default_rng(0)
    actions = [rng.uniform(-1.0, 1.0, (args.agents, 4)) for _ in range(8)]

    def stepper(env):
        count = [0]

        def step() -> int:
            env.step_arrays(actions[count[0] % len(actions)])
            count[0] += 1
            return env.num_envs

        return step

    steps = {name: stepper(env) for name, env in envs.items()}
    for step in steps.values():
        for _ in range(WORLD_WARMUP_STEPS):
            step()
    rates: dict[str, list[float]] = {name: [] for name in envs}
    for _ in range(args.repeats):
        for name, step in steps.items():
            rates[name].append(best_rate(step, 1, 0.4)["best"])
    print(f"LiDAR env step, {args.agents} agents, {args.threads} threads, best of {args.repeats}")
    print(f"{'case':<22} {'agent-steps/s':>14} {'columns in reach':>17} {'rays tested':>12}")
    for name, env in envs.items():
        p = env.sensor.params
        starts = env.world.track.starts[: env.n_agents]
        if env.worlds.per_world:
            work = np.array(
                [
                    tracer_work(env.worlds.world_columns(w), starts, p.n_rays, p.max_range)
                    for w in range(min(env.n_worlds, 256))
                ]
            ).mean(axis=0)
        else:
            work = tracer_work(env.world.columns, starts, p.n_rays, p.max_range)
        print(f"{name:<22} {max(rates[name]):>14,.0f} {work[0]:>17.1f} {work[1]:>12.1f}")
    shared = [max(rates[n]) for n in envs if n.startswith("shared")]
    pw = max(rates["per_world"])
    print(f"per_world / shared seed {args.seeds[0]}: {pw / shared[0]:.2f}x; "
          f"per_world / mean of the shared seeds: {pw / float(np.mean(shared)):.2f}x")  # fmt: skip


if __name__ == "__main__":
    main()

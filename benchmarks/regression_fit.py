"""How long DAgger's regression takes per rollout, and how much of it is normalization.

``python benchmarks/regression_fit.py [--frames 1 4] [--bins 0 31] [--updates 32]
[--net 128 128] [overrides]`` builds the env of ``+experiment=generalize`` (with the
overrides after it) for each frame count (``env.obs_frames``, 5 steps apart) and action
head (``--bins``: 0 the Gaussian, else ``algo.action_bins``), with the actor's hidden
layers ``--net``, fills a regression buffer with 200k random
observations and labels, and prints, on one torch thread:

- the time to normalize one minibatch with VecNormalize's float64 ``normalize_obs``
  (what the regression did before) and with the float32 torch function it uses now;
- the time of one fit of ``--updates`` gradient steps, as a rollout of training takes;
- the time of the deterministic actions of one minibatch (``predict``), as every step
  of the training's env takes for its agents.

Timings are the mean of 50 repeats (normalization, actions) and of one fit after a
warm-up.
"""

from __future__ import annotations

import argparse
import time

import numpy as np


def time_fit(frames: int, bins: int, updates: int, net: list[int], overrides: list[str]) -> None:
    """Print the normalization, fit and action times for ``frames`` frames and ``bins``
    bins (0: the Gaussian head)."""
    import torch
    from stable_baselines3 import PPO
    from stable_baselines3.common.vec_env import VecNormalize

    from swarmkit.apps.imitation import Regression
    from swarmkit.apps.policies import BinnedPolicy
    from swarmkit.apps.train import ImitationParams
    from swarmkit.core.env import make_env

    n = 200_000
    env = make_env(
        ["+experiment=generalize", *overrides],
        **{"env.n_worlds": 4, "env.obs_frames": frames, "env.obs_frame_every": 5},
    )
    norm = VecNormalize(env)
    dim = env.observation_space.shape[0]
    policy, head = ("MlpPolicy", {}) if bins == 0 else (BinnedPolicy, {"bins": bins})
    model = PPO(policy, norm, policy_kwargs={"net_arch": net, **head}, device="cpu")
    rng = np.random.default_rng(0)
    fit = Regression(model.policy, ImitationParams(teacher="planner", buffer=n), norm, rng)
    fit.samples.add(
        rng.normal(size=(n, dim)).astype(np.float32),
        rng.uniform(-1.0, 1.0, (n, env.action_space.shape[0])).astype(np.float32),
    )
    batch = fit.samples.obs[rng.integers(0, n, fit.batch_size)]
    normalize = fit._normalizer()

    def float64() -> None:
        torch.as_tensor(norm.normalize_obs(batch), dtype=torch.float32)

    def float32() -> None:
        normalize(torch.as_tensor(batch))

    what = "Gaussian" if bins == 0 else f"{bins} bins"
    print(f"{frames} frame(s), {dim} inputs, {what}, hidden {net}, minibatch {fit.batch_size}:")
    for name, fn in (("VecNormalize float64", float64), ("torch float32", float32)):
        fn()
        start = time.perf_counter()
        for _ in range(50):
            fn()
        print(f"  normalize, {name}: {(time.perf_counter() - start) / 50 * 1e3:.2f} ms")
    fit.fit(2)
    start = time.perf_counter()
    fit.fit(updates)
    print(f"  fit of {updates} updates: {time.perf_counter() - start:.2f} s")
    model.predict(batch, deterministic=True)
    start = time.perf_counter()
    for _ in range(50):
        model.predict(batch, deterministic=True)
    print(f"  actions of the minibatch: {(time.perf_counter() - start) / 50 * 1e3:.2f} ms")


def main() -> None:
    import torch

    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--frames", type=int, nargs="+", default=[1, 4])
    parser.add_argument("--bins", type=int, nargs="+", default=[0])
    parser.add_argument("--updates", type=int, default=32)
    parser.add_argument("--net", type=int, nargs="+", default=[128, 128])
    parser.add_argument("overrides", nargs="*")
    args = parser.parse_args()
    torch.set_num_threads(1)
    for frames in args.frames:
        for bins in args.bins:
            time_fit(frames, bins, args.updates, args.net, args.overrides)


if __name__ == "__main__":
    main()

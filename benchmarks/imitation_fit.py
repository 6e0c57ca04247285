"""How well a controller's actions can be learnt from the observations, and how well a
policy learnt them.

``python benchmarks/imitation_fit.py [--teacher boids] [--param key=value ...]
[--steps 6000] [overrides ...]`` flies the teacher (with those parameters) through
``n_worlds`` worlds for one episode length, then fits an MLP to its actions offline
(mean squared error, Adam) and prints the validation error per action dimension beside
the labels' variance and the share of it explained: what imitation can reach at best.

``python benchmarks/imitation_fit.py --model <model.zip> --stats <vecnormalize.pkl>
[overrides ...]`` instead prints a trained policy's error against the teacher on the
teacher's own flights.

Default overrides: ``+experiment=generalize``.
"""

from __future__ import annotations

import argparse
import pickle
import time

import numpy as np


def teacher_flights(overrides: list[str], teacher: str, steps: int, params: dict | None = None):
    """Observations and the teacher's actions (clipped to [-1, 1]) as it flies."""
    import swarmkit.controllers  # noqa: F401  (registers the controller plugins)
    from swarmkit.core.env import make_env
    from swarmkit.core.registry import CONTROLLERS

    env = make_env(overrides)
    ctrl = CONTROLLERS.build(teacher, params or {}, "teacher", env=env)
    obs = env.reset()
    xs, ys = [], []
    for _ in range(steps):
        action = np.clip(ctrl.act(obs), -1.0, 1.0)
        xs.append(obs.copy())
        ys.append(action)
        obs, _, _ = env.step_arrays(action)
    return np.concatenate(xs).astype(np.float32), np.concatenate(ys).astype(np.float32)


def fit(x: np.ndarray, y: np.ndarray, steps: int, hidden: list[int], seed: int) -> None:
    import torch

    rng = np.random.default_rng(seed)
    torch.manual_seed(seed)
    xn = (x - x.mean(0)) / (x.std(0) + 1e-6)
    order = rng.permutation(len(x))
    train, val = order[: int(0.9 * len(x))], order[int(0.9 * len(x)) :]
    xt, yt = torch.as_tensor(xn), torch.as_tensor(y)
    layers, width = [], x.shape[1]
    for h in hidden:
        layers += [torch.nn.Linear(width, h), torch.nn.ReLU()]
        width = h
    net = torch.nn.Sequential(*layers, torch.nn.Linear(width, y.shape[1]))
    opt = torch.optim.Adam(net.parameters(), 1e-3)
    print(f"labels' variance (validation): {np.round(y[val].var(0), 5)}")
    t0 = time.time()
    for step in range(1, steps + 1):
        batch = torch.as_tensor(rng.choice(train, 4096))
        loss = ((net(xt[batch]) - yt[batch]) ** 2).mean()
        opt.zero_grad()
        loss.backward()
        opt.step()
        if step % 1000 == 0 or step == steps:
            with torch.no_grad():
                err = ((net(xt[val]) - yt[val]) ** 2).mean(0).numpy()
            explained = 1.0 - err / np.maximum(y[val].var(0), 1e-12)
            print(
                f"step {step}: validation error {np.round(err, 5)}, variance explained "
                f"{np.round(explained, 2)} ({time.time() - t0:.0f} s)"
            )


def policy_error(x: np.ndarray, y: np.ndarray, model: str, stats: str) -> None:
    from stable_baselines3 import PPO

    policy = PPO.load(model, device="cpu").policy
    with open(stats, "rb") as f:
        norm = pickle.load(f)
    own = policy.predict(norm.normalize_obs(x), deterministic=True)[0]
    print(f"labels' mean square: {np.round(np.mean(y**2, axis=0), 5)}")
    print(f"labels' variance:    {np.round(y.var(0), 5)}")
    print(f"policy's error:      {np.round(np.mean((own - y) ** 2, axis=0), 5)}")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--teacher", default="boids", help="controller plugin")
    parser.add_argument(
        "--param", action="append", default=[], metavar="KEY=VALUE",
        help="a teacher parameter (repeatable), e.g. --param temperature=0.3",
    )  # fmt: skip
    parser.add_argument("--worlds", type=int, default=64, help="worlds flown")
    parser.add_argument("--flight-steps", type=int, default=1500, help="steps flown")
    parser.add_argument("--steps", type=int, default=6000, help="offline Adam steps")
    parser.add_argument("--hidden", type=int, nargs="+", default=[256, 256])
    parser.add_argument("--seed", type=int, default=7, help="env and fit seed")
    parser.add_argument("--model", help="a trained model.zip to score instead of fitting")
    parser.add_argument("--stats", help="its vecnormalize.pkl")
    parser.add_argument("overrides", nargs="*", default=["+experiment=generalize"])
    args = parser.parse_args()

    import torch

    torch.set_num_threads(1)
    overrides = [*args.overrides, f"env.n_worlds={args.worlds}", f"seed={args.seed}"]
    import yaml

    params = {}
    for item in args.param:
        key, sep, value = item.partition("=")
        if not sep or not key:
            parser.error(f"--param {item}: expected KEY=VALUE")
        params[key] = yaml.safe_load(value)
    x, y = teacher_flights(overrides, args.teacher, args.flight_steps, params)
    print(f"{len(x)} samples of {args.teacher}, observation size {x.shape[1]}")
    if args.model:
        policy_error(x, y, args.model, args.stats)
    else:
        fit(x, y, args.steps, args.hidden, args.seed)


if __name__ == "__main__":
    main()

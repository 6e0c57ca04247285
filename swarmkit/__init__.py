"""swarmkit: reinforcement learning of quadrotor swarm flight.

Plugins (dynamics, sensors, reward terms, worlds) are composed by Hydra configs into a
Numba-backed vectorized environment. ``compose(overrides)`` returns the config that
``swarmkit <command> <overrides>`` would use.
"""

from __future__ import annotations


def compose(overrides=(), *, resolve=True):
    """The config that ``swarmkit <command> <overrides>`` would use (see
    :func:`swarmkit.core.config.compose`)."""
    # Imported on use: the simulation is built without the config system.
    from swarmkit.core.config import compose as _compose

    return _compose(overrides, resolve=resolve)


def make_env(overrides=(), **values):
    """Compose the configs with ``overrides`` and build the :class:`SwarmVecEnv`.

    Keyword arguments are more overrides by config key: ``make_env(seed=3)``,
    ``make_env(**{"env.n_worlds": 8})``.
    """
    # Imported here so that `import swarmkit` does not load Stable-Baselines3 and torch.
    from swarmkit.core.env import make_env as _make_env

    return _make_env(overrides, **values)


__all__ = ["compose", "make_env"]
__version__ = "0.1.0"

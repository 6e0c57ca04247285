"""Run directories: what ``swarmkit train`` wrote, and who flies an evaluation.

``eval``, ``record`` and ``train resume=`` all start from a run directory: the overrides
the run was made with (Hydra's ``.hydra/overrides.yaml``), its checkpoints, and the policy
they hold. ``eval`` and ``record`` fly either that policy or a controller plugin.
"""

from __future__ import annotations

import re
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from swarmkit.core.errors import ConfigError

# Overrides that describe one launch, not the run: they are not replayed.
_NOT_REPLAYED = ("resume=", "run=", "hydra.", "episodes=", "checkpoint=", "controller=", "out=")


def run_overrides(run_dir: Path, key: str) -> list[str]:
    """The overrides a run was made with, minus launch-specific ones."""
    import yaml

    record = run_dir / ".hydra" / "overrides.yaml"
    if not record.is_file():
        raise ConfigError(
            f"{key}={run_dir}: not a swarmkit run directory (no .hydra/overrides.yaml); "
            f"give the folder `swarmkit train` printed"
        )
    return [o for o in yaml.safe_load(record.read_text()) or [] if not o.startswith(_NOT_REPLAYED)]


# What a test flight changes in a run's config before the user's overrides: the agents
# fly at their body's radius, without the margin they may have trained with.
TEST_OVERRIDES = ("env.collision_margin=0",)


def expand_run(
    args: list[str], key: str, then: Sequence[str] = ()
) -> tuple[Path | None, list[str]]:
    """Split ``key=<run dir>`` off ``args`` and put the run's own overrides first, then
    ``then``, then the user's.

    Later overrides win in Hydra, so what the user types now changes what the run had.
    """
    given = [a for a in args if a.startswith(f"{key}=")]
    if not given:
        return None, [*then, *args]
    run_dir = Path(given[-1].split("=", 1)[1]).expanduser().resolve()
    rest = [a for a in args if not a.startswith(f"{key}=")]
    return run_dir, [*run_overrides(run_dir, key), *then, *rest, f"{key}={run_dir}"]


def latest_checkpoint(run_dir: Path) -> tuple[Path, Path | None] | None:
    """The newest ``checkpoints/model_<steps>_steps.zip`` of a run and its normalization stats."""
    best: tuple[int, Path] | None = None
    for p in (run_dir / "checkpoints").glob("model_*_steps.zip"):
        m = re.match(r"model_(\d+)_steps\.zip", p.name)
        if m and (best is None or int(m.group(1)) > best[0]):
            best = (int(m.group(1)), p)
    if best is None:
        return None
    stats = run_dir / "checkpoints" / f"model_vecnormalize_{best[0]}_steps.pkl"
    return best[1], stats if stats.exists() else None


def model_files(run_dir: Path, which: str) -> tuple[Path, Path | None]:
    """The model (and its normalization stats) of a run: best, final, latest or a path."""
    if which in ("best", "final"):
        model = run_dir / which / "model.zip"
        stats: Path | None = run_dir / which / "vecnormalize.pkl"
        if which == "best" and not model.exists():
            return model_files(run_dir, "final")
    elif which == "latest":
        found = latest_checkpoint(run_dir)
        if found is None:
            raise ConfigError(f"checkpoint=latest: {run_dir / 'checkpoints'} holds no checkpoint")
        model, stats = found
    else:
        model = Path(which).expanduser().resolve()
        stats = _stats_beside(model)
    if not model.exists():
        raise ConfigError(
            f"checkpoint={which}: {model} does not exist; "
            "allowed: best, final, latest or a model.zip path"
        )
    if stats is not None and stats.exists():
        return model, stats
    if _normalizes(run_dir):
        # Flying a policy of a normalizing run on raw observations fails quietly.
        raise ConfigError(
            f"checkpoint={which}: no observation-normalization statistics for {model} "
            f"(expected {stats}), though the run at {run_dir} keeps them for its models"
        )
    return model, None


def _stats_beside(model: Path) -> Path:
    """Where a model's normalization statistics lie: ``vecnormalize.pkl`` in its folder
    (best/, final/, candidates), or the periodic checkpoint's own file."""
    m = re.fullmatch(r"model_(\d+)_steps\.zip", model.name)
    if m:
        return model.with_name(f"model_vecnormalize_{m.group(1)}_steps.pkl")
    return model.with_name("vecnormalize.pkl")


def _normalizes(run_dir: Path) -> bool:
    """Whether the run saved normalization statistics with any of its models."""
    return any(run_dir.glob("*/vecnormalize.pkl")) or any(
        run_dir.glob("checkpoints/model_vecnormalize_*_steps.pkl")
    )


def load_policy(run_dir: Path, which: str, env: Any) -> tuple[Callable, str, dict]:
    """A run's policy as ``act(obs) -> actions`` (deterministic), its label and provenance."""
    from stable_baselines3 import PPO
    from stable_baselines3.common.vec_env import VecNormalize

    model_path, stats_path = model_files(run_dir, which)
    model = PPO.load(str(model_path), device="cpu")
    if model.observation_space.shape != env.observation_space.shape:
        raise ConfigError(
            f"run={run_dir}: the policy observes {model.observation_space.shape[0]} values but "
            f"this env gives {env.observation_space.shape[0]}; "
            "keep the sensor and env.n_agents of the run"
        )
    norm = VecNormalize.load(str(stats_path), env) if stats_path else None
    if norm is not None:
        norm.training = False

    def act(obs: np.ndarray) -> np.ndarray:
        if norm is not None:
            obs = norm.normalize_obs(obs)
        return model.predict(obs, deterministic=True)[0]

    shown = model_path.relative_to(run_dir) if model_path.is_relative_to(run_dir) else model_path
    label = f"policy {shown}"
    return act, label, {"run": str(run_dir), "model": str(model_path)}


def check_episodes(plain: dict, default: int) -> int:
    episodes = plain.get("episodes", default)
    if isinstance(episodes, bool) or not isinstance(episodes, int) or not 1 <= episodes <= 4096:
        raise ConfigError(f"episodes={episodes!r}: expected an integer from 1 to 4096")
    return episodes


def check_actor(plain: dict, verb: str) -> None:
    """Refuse a command given neither or both of ``run=`` and ``controller=``."""
    from swarmkit.core.registry import CONTROLLERS

    if (plain.get("run") is None) == (plain.get("controller") is None):
        raise ConfigError(
            f"{verb} needs exactly one of run=<run dir> (a trained policy) or controller=<name> "
            f"(registered: {', '.join(CONTROLLERS.names())})"
        )


def actor(plain: dict, env: Any, verb: str) -> tuple[Callable, str, dict]:
    """Who flies: the run's policy (``run=``) or a controller plugin (``controller=``)."""
    from swarmkit.core.registry import CONTROLLERS

    check_actor(plain, verb)
    run, controller = plain.get("run"), plain.get("controller")
    if controller is not None:
        name = controller.get("name")
        params = {k: v for k, v in controller.items() if k != "name"}
        ctrl = CONTROLLERS.build(name, params, "controller", env=env)
        return ctrl.act, f"controller {name}", {"controller": name}
    return load_policy(Path(run), str(plain.get("checkpoint", "best")), env)

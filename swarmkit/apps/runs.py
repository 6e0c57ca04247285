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
from swarmkit.core.files import atomic_path

# Overrides that describe one launch, not the run: they are not replayed.
_NOT_REPLAYED = (
    "resume=",
    "run=",
    "hydra.",
    "episodes=",
    "checkpoint=",
    "controller=",
    "out=",
    "policy=",
)


def run_overrides(run_dir: Path, key: str) -> list[str]:
    """The overrides a run was made with, minus launch-specific ones."""
    import yaml

    record = run_dir / ".hydra" / "overrides.yaml"
    if not record.is_file():
        raise ConfigError(
            f"{key}={run_dir}: not a swarmkit run directory (no .hydra/overrides.yaml); "
            f"give the folder `swarmkit train` printed"
        )
    text = record.read_bytes()
    if not text.strip():  # Hydra writes `[]` for a run without overrides
        raise ConfigError(f"{key}={run_dir}: {record} is empty; it may have been cut short")
    try:
        overrides = yaml.safe_load(text) or []
    except (yaml.YAMLError, UnicodeDecodeError) as exc:
        raise ConfigError(
            f"{key}={run_dir}: {record} is not valid YAML ({_first_line(exc)})"
        ) from exc
    if not isinstance(overrides, list) or not all(isinstance(o, str) for o in overrides):
        raise ConfigError(f"{key}={run_dir}: {record} is not a list of overrides")
    return [o for o in overrides if not o.startswith(_NOT_REPLAYED)]


def _first_line(exc: BaseException) -> str:
    text = " ".join(str(exc).split())
    return f"{type(exc).__name__}: {text}" if text else type(exc).__name__


# What a test flight changes in a run's config before the user's overrides: the agents
# fly at their body's radius, without the margin they may have trained with.
TEST_OVERRIDES = ("env.collision_margin=0",)
# A run's overrides that a test flight does not replay: where its training episodes
# started (`reset=rewind reset.p_rewind=1.0`). Every evaluation and recording starts
# at the track's start, and a strategy's parameters would not fit the start's.
TRAINING_ONLY = ("reset=", "reset.", "+reset", "++reset", "~reset")


def expand_run(
    args: list[str], key: str, then: Sequence[str] = (), drop: tuple[str, ...] = ()
) -> tuple[Path | None, list[str]]:
    """Split ``key=<run dir>`` off ``args`` and put the run's own overrides first (less
    those starting with one of ``drop``), then ``then``, then the user's.

    Later overrides win in Hydra, so what the user types now changes what the run had.
    """
    given = [a for a in args if a.startswith(f"{key}=")]
    if not given:
        return None, [*then, *args]
    run_dir = Path(given[-1].split("=", 1)[1]).expanduser().resolve()
    rest = [a for a in args if not a.startswith(f"{key}=")]
    replayed = [o for o in run_overrides(run_dir, key) if not o.startswith(drop)]
    return run_dir, [*replayed, *then, *rest, f"{key}={run_dir}"]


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
        model = _checkpoint_path(run_dir, which)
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


def _checkpoint_path(run_dir: Path, which: str) -> Path:
    """``checkpoint=<path>``: a ``.zip`` file inside the run directory.

    A run's config flies its own models only: a model from elsewhere with the same
    observation size would fly quietly with settings it was not trained for. Loading
    a model also runs code stored in it, so it comes from the run that was trusted.
    """
    model = Path(which).expanduser().resolve()
    if model.suffix != ".zip":
        raise ConfigError(
            f"checkpoint={which}: not a .zip file; allowed: best, final, latest or the path "
            f"of a model .zip inside {run_dir}"
        )
    if not model.is_relative_to(run_dir.resolve()):
        raise ConfigError(
            f"checkpoint={which}: {model} lies outside the run directory {run_dir}; a run "
            "flies its own models (to fly another run's, give run=<that run's dir>)"
        )
    return model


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


def load_sb3(model_path: Path, stats_path: Path | None) -> tuple[Any, Any | None]:
    """A run's SB3 model and its ``VecNormalize`` statistics, or a one-line error naming
    the file that does not load.

    Both files are pickles (the zip holds pickled objects beside the weights): loading
    them runs whatever code they hold, so a run directory is trusted like code.
    """
    import pickle

    from stable_baselines3 import PPO
    from stable_baselines3.common.vec_env import VecNormalize

    try:
        model = PPO.load(str(model_path), device="cpu")
    except Exception as exc:  # a bad zip fails in zipfile, pickle, torch or SB3 itself
        raise ConfigError(
            f"{model_path}: not a readable Stable-Baselines3 model ({_reason(exc)})"
        ) from exc
    if stats_path is None:
        return model, None
    try:
        with open(stats_path, "rb") as f:
            norm = pickle.load(f)
    except Exception as exc:
        raise ConfigError(
            f"{stats_path}: not readable normalization statistics ({_reason(exc)})"
        ) from exc
    if not isinstance(norm, VecNormalize):
        raise ConfigError(f"{stats_path}: holds a {type(norm).__name__}, not a VecNormalize")
    norm.training = False
    return model, norm


def _reason(exc: BaseException) -> str:
    text = " ".join(str(exc).split())[:200]
    return f"{type(exc).__name__}: {text}" if text else type(exc).__name__


def sb3_act(model: Any, norm: Any | None) -> Callable[[np.ndarray], np.ndarray]:
    """``act(obs) -> actions``: SB3's deterministic prediction after the run's normalization."""

    def act(obs: np.ndarray) -> np.ndarray:
        if norm is not None:
            obs = norm.normalize_obs(obs)
        return model.predict(obs, deterministic=True)[0]

    return act


def load_policy(run_dir: Path, which: str, env: Any) -> tuple[Callable, str, dict]:
    """A run's policy as ``act(obs) -> actions`` (deterministic), its label and provenance."""
    model_path, stats_path = model_files(run_dir, which)
    model = load_model(model_path, f"checkpoint={which}", device="cpu")
    want, got = model.observation_space.shape[0], env.observation_space.shape[0]
    if want != got:
        raise ConfigError(
            f"run={run_dir}: the policy {model_path} observes {want} values but this env "
            f"gives {got} (expected {want}, got {got}); keep the sensor, env.n_agents and "
            "env.obs_frames of the run"
        )
    norm = load_stats(stats_path, env, f"checkpoint={which}") if stats_path else None
    if norm is not None:
        norm.training = False
    shown = model_path.relative_to(run_dir) if model_path.is_relative_to(run_dir) else model_path
    label = f"policy {shown}"
    return sb3_act(model, norm), label, {"run": str(run_dir), "model": str(model_path)}


# -- model files ---------------------------------------------------------------------
# A model .zip holds cloudpickled objects and the statistics .pkl is a pickle: loading
# either runs code stored in the file, so a run directory is trusted like code.


def load_model(path: Path, where: str, **kwargs: Any) -> Any:
    """``PPO.load(path, **kwargs)``; a file that is not a readable model raises
    :class:`ConfigError` naming ``where`` (the override that chose it) and the file."""
    from stable_baselines3 import PPO

    try:
        return PPO.load(str(path), **kwargs)
    except Exception as exc:  # a truncated zip, a foreign file, spaces that differ
        raise ConfigError(f"{where}: cannot load the model {path}: {_first_line(exc)}") from exc


def load_stats(path: Path, venv: Any, where: str) -> Any:
    """``VecNormalize.load(path, venv)`` with the same one-line failure as :func:`load_model`."""
    from stable_baselines3.common.vec_env import VecNormalize

    try:
        stats = VecNormalize.load(str(path), venv)
    except Exception as exc:
        raise ConfigError(
            f"{where}: cannot load the normalization statistics {path}: {_first_line(exc)}"
        ) from exc
    if not isinstance(stats, VecNormalize):
        raise ConfigError(f"{where}: {path} holds a {type(stats).__name__}, not VecNormalize")
    return stats


def save_model(model: Any, path: Path) -> None:
    """``model.save`` to ``path`` atomically: the old file or the new, never half of one."""
    with atomic_path(path) as tmp:
        model.save(str(tmp))


def save_stats(venv: Any, path: Path) -> None:
    """``VecNormalize.save`` to ``path`` atomically."""
    with atomic_path(path) as tmp:
        venv.save(str(tmp))


def check_episodes(plain: dict, default: int) -> int:
    episodes = plain.get("episodes", default)
    if isinstance(episodes, bool) or not isinstance(episodes, int) or not 1 <= episodes <= 4096:
        raise ConfigError(f"episodes={episodes!r}: expected an integer from 1 to 4096")
    return episodes


def check_actor(plain: dict, verb: str) -> None:
    """Refuse a command given no actor or two: ``run=`` (its SB3 model, or with
    ``policy=onnx`` its exported file), ``policy=<file.onnx>`` or ``controller=``."""
    from swarmkit.core.registry import CONTROLLERS

    run, controller, policy = plain.get("run"), plain.get("controller"), plain.get("policy")
    if policy == "onnx" and run is None:
        raise ConfigError(
            "policy=onnx flies the exported file of a run: give run=<run dir> with it, "
            "or policy=<file.onnx>"
        )
    if policy is not None and policy != "onnx" and run is not None:
        raise ConfigError(
            f"policy={policy} brings its own config: give it without run=, or fly the "
            f"run's own export with run=<run dir> policy=onnx"
        )
    given = (run is not None) + (controller is not None) + (policy not in (None, "onnx"))
    if given != 1:
        raise ConfigError(
            f"{verb} needs exactly one of run=<run dir> (a trained policy; policy=onnx flies "
            f"its export), policy=<file.onnx> (an exported policy) or controller=<name> "
            f"(registered: {', '.join(CONTROLLERS.names())})"
        )


def actor(plain: dict, env: Any, verb: str) -> tuple[Callable, str, dict]:
    """Who flies: the run's policy (``run=``), an exported one (``policy=``) or a
    controller plugin (``controller=``)."""
    from swarmkit.core.registry import CONTROLLERS

    check_actor(plain, verb)
    run, controller = plain.get("run"), plain.get("controller")
    if controller is not None:
        name = controller.get("name")
        params = {k: v for k, v in controller.items() if k != "name"}
        ctrl = CONTROLLERS.build(name, params, "controller", env=env)
        return ctrl.act, f"controller {name}", {"controller": name}
    if plain.get("policy") is not None:
        from swarmkit.apps.export import onnx_actor

        return onnx_actor(plain, env)
    return load_policy(Path(run), str(plain.get("checkpoint", "best")), env)

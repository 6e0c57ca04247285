"""Config composition: the same Hydra configs for the CLI and the Python API.

The configs live in the top-level ``conf/`` folder, which installs as the package
``swarmkit.conf``; third-party packages add their own config folders through the
entry point group ``swarmkit.conf`` (value: an importable package holding group folders
such as ``dynamics/`` or ``world/``).
"""

from __future__ import annotations

import importlib
import os
from collections.abc import Sequence
from importlib import metadata
from pathlib import Path

from omegaconf import DictConfig, OmegaConf

from swarmkit.core.errors import ConfigError

CONFIG_NAME = "config"


def conf_dir() -> Path:
    """The folder holding swarmkit's own configs."""
    module = importlib.import_module("swarmkit.conf")
    return Path(next(iter(module.__path__))).resolve()


def plugin_conf_dirs() -> list[Path]:
    """Config folders contributed by installed plugin packages."""
    dirs = []
    for ep in metadata.entry_points(group="swarmkit.conf"):
        try:
            module = importlib.import_module(ep.value)
        except Exception as exc:
            raise ConfigError(
                f"config folder {ep.value!r} of entry point {ep.name!r} failed to import: {exc}"
            ) from exc
        dirs.append(Path(next(iter(module.__path__))).resolve())
    return dirs


def searchpath_override(extra: Sequence[str] = ()) -> list[str]:
    """The ``hydra.searchpath=[...]`` override that adds plugin config folders."""
    paths = [f"file://{d}" for d in plugin_conf_dirs()] + list(extra)
    if not paths:
        return []
    return ["hydra.searchpath=[" + ",".join(repr(p) for p in paths) + "]"]


# Settings whose value is a mapping of a dataclass's fields (train.imitation and its
# kin), checked field by field when the training reads them. An experiment lists only
# the fields it changes, and Hydra would refuse an override of any other field as a new
# key ("Could not override"); overrides of these are therefore forced (``++``), so that
# ``train.imitation.action_noise=0.1`` and ``train.imitation={...}`` merge into what the
# experiment set, a misspelt field failing at its dataclass.
OPEN_MAPPINGS = ("train.imitation", "train.curriculum", "train.init_from")


def open_mappings(overrides: Sequence[str]) -> list[str]:
    """``overrides`` with those of :data:`OPEN_MAPPINGS` and their fields forced (``++``)."""
    out = []
    for o in overrides:
        key = o.split("=", 1)[0]
        if "=" in o and any(key == k or key.startswith(f"{k}.") for k in OPEN_MAPPINGS):
            o = f"++{o}"
        out.append(o)
    return out


def _split_searchpath(overrides: Sequence[str]) -> tuple[list[str], list[str]]:
    rest, extra = [], []
    for o in overrides:
        if o.startswith("hydra.searchpath="):
            value = o.split("=", 1)[1].strip()
            extra.extend(p.strip().strip("'\"") for p in value.strip("[]").split(",") if p.strip())
        else:
            rest.append(o)
    return rest, extra


def compose(overrides: Sequence[str] = (), *, resolve: bool = True) -> DictConfig:
    """Compose ``conf/config.yaml`` with Hydra ``overrides`` and return the config.

    This is what ``swarmkit <command> <overrides>`` composes, without changing the working
    directory or creating an output folder. Errors in the overrides raise
    :class:`ConfigError` with Hydra's message.
    """
    import yaml
    from hydra import compose as hydra_compose
    from hydra import initialize_config_dir
    from hydra.core.global_hydra import GlobalHydra
    from hydra.errors import HydraException
    from hydra.initialize import get_gh_backup, restore_gh_from_backup
    from omegaconf.errors import OmegaConfBaseException

    overrides = open_mappings([str(o) for o in overrides])
    rest, extra = _split_searchpath(overrides)
    backup = get_gh_backup()
    GlobalHydra.instance().clear()
    try:
        with initialize_config_dir(
            config_dir=str(conf_dir()), job_name="swarmkit", version_base="1.3"
        ):
            cfg = hydra_compose(CONFIG_NAME, overrides=searchpath_override(extra) + rest)
    except (HydraException, OmegaConfBaseException) as exc:
        raise ConfigError(_one_line(exc)) from exc
    except yaml.YAMLError as exc:  # a config file that is not YAML, or cut short
        raise ConfigError(f"invalid YAML: {_one_line(exc)}") from exc
    finally:
        restore_gh_from_backup(backup)
    if "experiment" in cfg:
        # An experiment's settings are global; a file without the header (an empty one
        # too) lands under `experiment`, where nothing reads it.
        given = [o for o in rest if o.lstrip("+").startswith("experiment=")]
        raise ConfigError(
            f"{given[-1] if given else '+experiment'}: the experiment file is empty or does "
            "not start with `# @package _global_`, so none of its settings would apply"
        )
    if resolve:
        try:
            OmegaConf.resolve(cfg)
        except OmegaConfBaseException as exc:
            raise ConfigError(_one_line(exc)) from exc
    return cfg


def _one_line(exc: BaseException) -> str:
    text = str(exc).strip()
    lines = [ln.strip() for ln in text.splitlines() if ln.strip()]
    # Hydra's messages put the useful part first and the "Available options" after.
    return " ".join(lines) if len(lines) <= 6 else " ".join(lines[:6]) + " ..."


def full_error() -> bool:
    """True when the user asked for full tracebacks."""
    return os.environ.get("HYDRA_FULL_ERROR", "") == "1"

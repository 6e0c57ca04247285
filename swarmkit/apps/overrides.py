"""Overrides a command cannot honour, refused before anything runs.

Hydra accepts any override that composes; some of them a command then replaces or never
reads (``eval`` flies one world per episode whatever ``env.n_worlds`` says). Each such
override typed on the command line is refused here with one line: the key and why.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

from swarmkit.core.errors import ConfigError


@dataclass(frozen=True)
class Rule:
    """``key`` (or any key under it) is not honoured by a command, because ``why``.

    ``allowed`` is a value the command does honour: the one it sets itself.
    """

    key: str
    why: str
    allowed: Any = None

    def matches(self, key: str) -> bool:
        return key == self.key or key.startswith(f"{self.key}.")


_FLOWN = "it flies a trained policy or a controller and does not train"
_START = "every episode starts at the track's start (reset=start), the same for every policy"

RULES: dict[str, tuple[Rule, ...]] = {
    "train": (
        Rule("run", "train does not fly a run; continue one with resume=<run dir>"),
        Rule("checkpoint", "a resumed run goes on from its newest checkpoint"),
        Rule("controller", "train learns a policy; eval and record fly controllers"),
        Rule(
            "episodes",
            "train's evaluations fly train.eval_episodes and its selection train.select_episodes",
        ),
        Rule("out", "out= names the file of swarmkit record"),
    ),
    "eval": (
        Rule("train", f"eval {_FLOWN}"),
        Rule("algo", f"eval {_FLOWN}"),
        Rule("resume", "eval does not train; give run=<run dir>"),
        Rule("env.n_worlds", "eval flies one world per episode; set episodes=N"),
        Rule("reset", f"in eval {_START}", allowed="start"),
        Rule("out", "eval writes eval.json into its own folder; out= is for swarmkit record"),
    ),
    "record": (
        Rule("train", f"record {_FLOWN}"),
        Rule("algo", f"record {_FLOWN}"),
        Rule("resume", "record does not train; give run=<run dir>"),
        Rule(
            "env.n_worlds",
            "record flies one world per episode, up to 16 at once; set episodes=N",
        ),
        Rule("reset", f"in a recording {_START}", allowed="start"),
        Rule("sensor.full_scan", "recordings trace every ray to its return", allowed=True),
    ),
}


def parse(args: Sequence[str]) -> list[Any]:
    """Hydra's parse of the overrides in ``args`` (flags skipped); [] when they do not
    parse, which composing them then reports."""
    from hydra.core.override_parser.overrides_parser import OverridesParser

    overrides = [a for a in args if not a.startswith("-")]
    try:
        return OverridesParser.create().parse_overrides(overrides)
    except Exception:
        return []


def refuse_unhonoured(command: str, args: Sequence[str], extra: Sequence[Rule] = ()) -> None:
    """Raise :class:`ConfigError` for the first override in ``args`` (as the user typed
    them) that ``command`` would replace or ignore, and for a new top-level key."""
    rules = (*RULES.get(command, ()), *extra)
    known = top_level_keys()
    for o in parse(args):
        key = o.key_or_group
        if o.package is None and not key.startswith("hydra"):
            root = key.split(".")[0]
            if (o.is_add() or o.is_force_add()) and root not in known:
                raise ConfigError(
                    f"{o.input_line}: {root!r} is not a swarmkit setting, so nothing would "
                    f"read it; the top-level keys are {', '.join(sorted(known))}"
                )
        for rule in rules:
            if rule.matches(key) and not (
                rule.allowed is not None and key == rule.key and o.value() == rule.allowed
            ):
                raise ConfigError(
                    f"{o.input_line}: swarmkit {command} cannot honour it: {rule.why}"
                )


def top_level_keys() -> set[str]:
    """The keys of the root config and the names of every config group."""
    from omegaconf import OmegaConf

    from swarmkit.core.config import CONFIG_NAME, conf_dir, plugin_conf_dirs

    root = OmegaConf.load(conf_dir() / f"{CONFIG_NAME}.yaml")
    keys = {str(k) for k in root if k not in ("defaults", "hydra")}
    for folder in (conf_dir(), *plugin_conf_dirs()):
        keys |= {p.name for p in folder.iterdir() if p.is_dir() and not p.name.startswith("_")}
    # conf/suite holds the evaluation suites that `eval suite=` reads, not a config group.
    return keys - {"hydra", "suite"}


# Settings a resumed run can change: Stable-Baselines3 restores every other one from
# the checkpoint, and the statistics file keeps its own normalization switches.
RESUMABLE_ALGO = ("learning_rate", "learning_rate_final", "device")


def refuse_algo_changes(run_args: Sequence[str], args: Sequence[str], run_dir: Any) -> None:
    """Refuse ``algo`` settings that ``args`` change from the run's own ``run_args``
    which a resumed run cannot apply; names every one of them."""
    from swarmkit.core.config import compose

    before = compose(run_args).get("algo", {})
    after = compose([*run_args, *args]).get("algo", {})
    changed = [
        f"algo.{k}"
        for k in sorted(set(before) | set(after))
        # `name` labels the settings; what matters is whether any of them differ.
        if k not in (*RESUMABLE_ALGO, "name") and before.get(k) != after.get(k)
    ]
    if changed:
        raise ConfigError(
            f"resume={run_dir}: {', '.join(changed)} cannot change in a resumed run (the "
            f"checkpoint keeps the settings it trained with); only algo."
            f"{', algo.'.join(RESUMABLE_ALGO)} can; start a new run to change the others"
        )

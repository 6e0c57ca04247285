"""The ``swarmkit`` console script.

The first argument picks the subcommand; everything after it goes to that subcommand
unchanged, as Hydra overrides for the commands that compose configs
(``swarmkit train +experiment=lidar world.seed=3``).
"""

from __future__ import annotations

import importlib
import sys
import traceback
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path

from swarmkit.core.config import (
    CONFIG_NAME,
    compose,
    conf_dir,
    full_error,
    open_mappings,
    searchpath_override,
)
from swarmkit.core.errors import ConfigError

EXIT_USAGE = 2


@dataclass(frozen=True)
class Command:
    """A subcommand: ``target`` is ``module:function`` taking the argument list.

    ``usage`` is the argument line of a command that Hydra does not parse, printed for
    ``-h``/``--help``; None leaves ``--help`` to Hydra (the config groups and options).
    """

    name: str
    target: str
    summary: str
    usage: str | None = None


COMMANDS: dict[str, Command] = {}


def command(name: str, target: str, summary: str, usage: str | None = None) -> None:
    COMMANDS[name] = Command(name, target, summary, usage)


command(
    "train",
    "swarmkit.apps.train:train_command",
    "train a swarm policy with PPO (+experiment=NAME, resume=<run dir>)",
)
command(
    "eval",
    "swarmkit.apps.evaluate:eval_command",
    "evaluate a run (run=<dir> [policy=onnx]), an export (policy=<file.onnx>) or a controller",
)
command(
    "record",
    "swarmkit.apps.recording:record_command",
    "record flights of a run, an export or a controller into a Rerun .rrd (out=flight.rrd)",
)
command(
    "export",
    "swarmkit.apps.export:export_command",
    "write a run's policy as one ONNX file with its interface (fly: eval policy=<file>)",
    usage="run=<run dir> [checkpoint=best] [out=<file.onnx>] [--bench] | "
    "policy=<file.onnx> --bench",
)
command(
    "view",
    "swarmkit.apps.recording:view_command",
    "open a .rrd recording in Rerun's viewer (--web: in a browser; --bind ADDR: listen beyond "
    "127.0.0.1)",
    usage="<file.rrd> [--web] [--bind ADDR]",
)
command(
    "plugins",
    "swarmkit.apps.cli:plugins_command",
    "list every registered plugin of each kind",
    usage="",
)
command(
    "config",
    "swarmkit.apps.cli:config_command",
    "print the composed config for the given overrides",
    usage="[overrides ...]",
)
command(
    "bench",
    "swarmkit.apps.bench:bench_command",
    "time the simulator, JIT and PPO (--quick)",
    usage="[--quick] [out=bench.json] [overrides ...]",
)


def _usage() -> str:
    width = max(len(c) for c in COMMANDS)
    lines = [
        "usage: swarmkit <command> [hydra overrides ...]",
        "",
        "commands:",
        *(f"  {c.name:<{width}}  {c.summary}" for c in COMMANDS.values()),
        "",
        "Overrides follow Hydra's syntax: group=option, key=value, +key=value, ~key.",
        "Example: swarmkit config +experiment=lidar world.seed=3",
        "Errors print one line and exit with 2; set HYDRA_FULL_ERROR=1 for a traceback.",
    ]
    return "\n".join(lines)


def main(argv: Sequence[str] | None = None) -> int:
    args = list(sys.argv[1:] if argv is None else argv)
    if not args or args[0] in ("-h", "--help", "help"):
        print(_usage())
        return 0 if args else EXIT_USAGE
    name, rest = args[0], args[1:]
    if name not in COMMANDS:
        print(
            f"error: unknown command {name!r}; commands: {', '.join(COMMANDS)}",
            file=sys.stderr,
        )
        return EXIT_USAGE
    cmd = COMMANDS[name]
    if cmd.usage is not None and {"-h", "--help"} & set(rest):
        print(f"usage: swarmkit {name} {cmd.usage}".rstrip() + f"\n\n{cmd.summary}")
        return 0
    module, func = cmd.target.split(":")
    fn: Callable[[list[str]], int | None] = getattr(importlib.import_module(module), func)
    try:
        return int(fn(rest) or 0)
    except ConfigError as exc:
        return report(exc)


def report(exc: BaseException) -> int:
    """Print one line for a bad input (or the traceback when asked) and return 2."""
    if full_error():
        traceback.print_exception(exc)
    else:
        print(f"error: {exc}", file=sys.stderr)
    return EXIT_USAGE


def run_hydra_app(
    name: str, task: Callable[..., object], args: list[str], folder_under: Path | None = None
) -> int:
    """Run ``task(cfg)`` under ``hydra.main`` so it gets an output folder and sweeps.

    The overrides are composed once first (unless sweeping), so a wrong override
    fails with one line and exit code 2 before Hydra creates any folder. With
    ``folder_under``, a single job that names no ``hydra.run.dir`` gets a new folder
    there, named by the time (:func:`swarmkit.core.files.new_folder`).
    """
    import time

    import hydra

    from swarmkit.core.files import new_folder

    flags = {a for a in args if a.startswith("-")}
    overrides = open_mappings([a for a in args if not a.startswith("-")])
    if flags & {"-m", "--multirun"}:
        check_sweep(overrides)
    elif not flags & {"-h", "--help", "--hydra-help", "-i", "--info"}:
        compose(overrides)
        if folder_under is not None and not any(a.startswith("hydra.run.dir=") for a in overrides):
            folder = new_folder(folder_under, time.strftime("%Y-%m-%d_%H-%M-%S"))
            overrides = [*overrides, f"hydra.run.dir={folder}"]

    def wrapped(cfg: object) -> object:
        try:
            return task(cfg)
        except ConfigError as exc:
            _remove_empty_output_dir()
            sys.exit(report(exc))

    wrapped.__module__ = task.__module__
    wrapped.__qualname__ = task.__qualname__
    app = hydra.main(config_path=str(conf_dir()), config_name=CONFIG_NAME, version_base="1.3")(
        wrapped
    )
    saved = sys.argv
    # Flags first: argparse takes the positional overrides in one run.
    sys.argv = [
        f"swarmkit {name}",
        *[a for a in args if a.startswith("-")],
        *searchpath_override(),
        f"hydra.job.name={name}",
        *overrides,
    ]
    try:
        app()
    finally:
        sys.argv = saved
    return 0


def check_sweep(overrides: list[str]) -> None:
    """Compose the jobs of a sweep before Hydra launches any, so that a wrong value fails
    like a single run's: one line, exit code 2, no folder made.

    Job i takes value i (cycling) of every swept key: each value is composed at least
    once, in max(values per key) compositions rather than the whole grid. Sweeps that
    only the sweeper can expand (``interval``, ``glob``) are left to it.
    """
    from swarmkit.apps.overrides import parse

    parsed = parse(overrides)
    if not parsed:  # Hydra's parser refused them; composing says why
        compose(overrides)
        return
    columns: list[list[str]] = []
    for o in parsed:
        if not o.is_sweep_override():
            columns.append([o.input_line])
            continue
        try:
            values = list(o.sweep_string_iterator())
        except Exception:
            continue
        columns.append([f"{o.get_key_element()}={v}" for v in values] or [o.input_line])
    for i in range(max((len(c) for c in columns), default=1)):
        compose([c[i % len(c)] for c in columns])


def _remove_empty_output_dir() -> None:
    """Remove the output folder Hydra made for a job that failed before writing anything."""
    import shutil
    from pathlib import Path

    from hydra.core.hydra_config import HydraConfig

    out = Path(HydraConfig.get().runtime.output_dir)
    names = {p.name for p in out.iterdir()} if out.is_dir() else set()
    if names <= {".hydra", f"{HydraConfig.get().job.name}.log"}:
        shutil.rmtree(out, ignore_errors=True)


# -- built-in commands ---------------------------------------------------------------


def plugins_command(args: list[str]) -> int:
    """``swarmkit plugins``: every registered plugin of each kind and its package."""
    from swarmkit.core.registry import REGISTRIES

    if args:
        raise ConfigError(f"plugins takes no arguments, got {' '.join(args)!r}")
    rows = []
    for kind, registry in REGISTRIES.items():
        for plugin in registry.names():
            rows.append((kind, plugin, registry.source(plugin)))
    w0 = max(len(r[0]) for r in rows + [("kind", "", "")])
    w1 = max(len(r[1]) for r in rows + [("", "name", "")])
    print(f"{'kind':<{w0}}  {'name':<{w1}}  package")
    for kind, plugin, source in rows:
        print(f"{kind:<{w0}}  {plugin:<{w1}}  {source}")
    return 0


def config_command(args: list[str]) -> int:
    """``swarmkit config [overrides]``: print the composed, resolved config as YAML."""
    from omegaconf import OmegaConf

    from swarmkit.apps.overrides import refuse_unhonoured

    refuse_unhonoured("config", args)
    cfg = compose(args)
    print(OmegaConf.to_yaml(cfg), end="")
    return 0


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())

"""``swarmkit eval run=<dir> | controller=<name> suite=<name or file>``: one policy, many cases.

A suite is a YAML file (``conf/suite/<name>.yaml``, or any path) listing cases, each a
set of overrides on top of the command's own. Every case flies the same seeded episodes
whoever flies it, so a policy and the scripted controllers compare case by case: a
case's world and start noise come from the suite alone, never from the run's experiment
(which may have trained on other worlds) nor from the command line. The command prints
one table and writes one ``eval.json`` holding every case's metrics.
"""

from __future__ import annotations

import math
import sys
import time
from pathlib import Path
from typing import Any

from swarmkit.apps.export import Trained
from swarmkit.apps.overrides import Rule
from swarmkit.core.config import compose, conf_dir
from swarmkit.core.errors import ConfigError
from swarmkit.core.files import new_folder, write_json


def suite_file(name: str) -> Path:
    """The suite called ``name`` in ``conf/suite``, or the YAML file at that path."""
    path = Path(name).expanduser()
    if path.suffix in (".yaml", ".yml"):
        if not path.is_file():
            raise ConfigError(f"suite={name}: no such file")
        return path
    shipped = conf_dir() / "suite" / f"{name}.yaml"
    if not shipped.is_file():
        known = sorted(p.stem for p in (conf_dir() / "suite").glob("*.yaml"))
        raise ConfigError(f"suite={name}: unknown suite; one of {', '.join(known)} or a .yaml path")
    return shipped


def load_suite(name: str) -> tuple[int, list[str], dict[str, list[str]]]:
    """The suite's episodes per case, the overrides of every case (its ``seed``) and its
    cases (name -> overrides)."""
    import yaml

    path = suite_file(name)
    try:
        spec = yaml.safe_load(path.read_text()) or {}
    except yaml.YAMLError as exc:
        raise ConfigError(
            f"suite={name}: {path} is not valid YAML ({exc.__class__.__name__})"
        ) from None
    cases = spec.get("cases")
    if not isinstance(cases, dict) or not cases:
        raise ConfigError(f"suite={name}: {path} needs `cases: {{name: {{overrides: [...]}}}}`")
    out = {}
    for case, entry in cases.items():
        over = (entry or {}).get("overrides", []) if isinstance(entry, dict) else None
        if not isinstance(over, list) or not all(isinstance(o, str) for o in over):
            raise ConfigError(
                f"suite={name}: case {case!r} needs `overrides:` as a list of strings"
            )
        out[str(case)] = over
    episodes = spec.get("episodes", 100)
    if isinstance(episodes, bool) or not isinstance(episodes, int) or episodes < 1:
        raise ConfigError(f"suite={name}: episodes={episodes!r}: expected an integer >= 1")
    common = [f"seed={int(spec['seed'])}"] if "seed" in spec else []
    return episodes, common, out


# What makes a case's episodes: its world (layouts, tracks, random-track ranges) and the
# noise on its starts. They come from the suite alone, so that a run whose experiment
# trained on other worlds flies the very episodes a controller flies.
EPISODE_KEYS = ("world", "env.start_jitter")
SUITE_RULES = tuple(
    Rule(key, "a suite's cases set the world and the starts they fly; write a case for it")
    for key in EPISODE_KEYS
)


def episodes_of_case(
    rest: list[str], common: list[str], over: list[str], trained: Trained | None = None
) -> tuple[dict[str, Any], str | None]:
    """The plain config of one case: the flyer's (``rest``: its run's overrides, then the
    typed ones) with the case's overrides, and the case's episodes from the suite alone.

    A run (``trained``) flies the config it trained with except what the typed overrides
    or the case change, as ``swarmkit eval run=`` does; the second value names the
    settings where today's config files would have flown it otherwise.
    """
    from swarmkit.apps.export import copy_at, drift_line
    from swarmkit.core.env import to_plain

    given = [*rest, *common, *over]
    today = to_plain(compose(given))
    flown = today if trained is None else trained.pin(today, given)
    episode = to_plain(compose([*common, *over]))
    for plain in (today, flown):
        for key in EPISODE_KEYS:
            copy_at(episode, plain, key.split("."))
    return flown, drift_line(trained.source, today, flown) if trained else None


def run_suite(args: list[str], run_dir: Path | None) -> int:
    """Fly every case of the suite named in ``args`` and report them together."""
    from swarmkit.apps.evaluate import describe_worlds, episodes_config, rollout, summarize
    from swarmkit.apps.runs import actor, check_actor
    from swarmkit.core.env import SwarmVecEnv

    name = [a for a in args if a.startswith("suite=")][-1].split("=", 1)[1]
    rest = [a for a in args if not a.startswith(("suite=", "hydra."))]
    episodes, common, cases = load_suite(name)
    given = [a for a in rest if a.startswith("episodes=")]
    if given:
        episodes = int(given[-1].split("=", 1)[1])
    stamp = time.strftime("%Y-%m-%d_%H-%M-%S")
    base = run_dir / "eval" if run_dir else Path("runs") / "eval"
    # Compose every case and build its world before flying any, so that a bad case (a
    # misspelt key, a missing mesh file) fails in seconds, not after the others flew.
    trained = Trained.of_run(run_dir) if run_dir else None
    plains, drift = {}, {}
    for case, over in cases.items():
        try:
            plains[case], line = episodes_of_case(rest, common, over, trained)
            if line:
                drift.setdefault(line, []).append(case)
            SwarmVecEnv(episodes_config(plains[case], 1)).close()
        except ConfigError as exc:
            raise ConfigError(f"suite case {case!r}: {exc}") from exc
        check_actor(plains[case], "eval")
    for line, which in drift.items():
        print(f"{line} (cases: {', '.join(which)})", file=sys.stderr)
    results: dict[str, Any] = {}
    who = ""
    for case, plain in plains.items():
        env = SwarmVecEnv(episodes_config(plain, episodes))
        act, who, extra = actor(plain, env, "eval")
        metrics = summarize(rollout(env, act), env, log=True)
        metrics.update(extra)
        metrics["worlds"] = describe_worlds(env)
        metrics["overrides"] = cases[case]
        results[case] = metrics
        p = metrics["success_rate"]
        print(f"{case}: success {p:.2f} on {describe_worlds(env)}", flush=True)
    report = {"suite": Path(name).stem, "flown_by": who, "cases": results}
    # Named by the time the suite started, in a folder no other evaluation shares.
    out_dir = new_folder(base, f"{stamp}_{Path(name).stem}")
    write_json(out_dir / "eval.json", report)
    print_suite(report)
    print(f"wrote {out_dir / 'eval.json'}")
    return 0


def standard_error(p: float, n: int) -> float:
    """The binomial standard error of a success rate ``p`` over ``n`` episodes."""
    return math.sqrt(max(p * (1.0 - p), 0.0) / n) if n else float("nan")


def print_suite(report: dict[str, Any]) -> None:
    from rich.console import Console
    from rich.table import Table

    table = Table(title=f"suite {report['suite']}: {report['flown_by']}")
    for col in ("case", "agents", "success", "time [s]", "distance [m]", "order", "ends"):
        table.add_column(col, justify="left" if col in ("case", "ends") else "right")
    for case, m in report["cases"].items():
        n = m["n_episodes"]
        p = m["success_rate"]
        t = m["completion_time_s"]["mean"]
        d = (m["inter_agent_distance_m"] or {}).get("mean")
        o = m["order_mean"]
        ends = ", ".join(f"{k} {v}" for k, v in m["end_reasons"].items() if v)
        table.add_row(
            case,
            str(m["n_agents"]),
            f"{p:.2f} ± {standard_error(p, n):.2f}",
            "-" if t is None else f"{t:.1f}",
            "-" if d is None else f"{d:.2f}",
            "-" if o is None else f"{o:.2f}",
            ends,
        )
    Console().print(table)

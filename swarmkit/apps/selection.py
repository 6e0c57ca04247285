"""Which model a run keeps: the best few periodic evaluations, flown again on fresh episodes.

Periodic evaluations are short (``train.eval_episodes``, 32 by default) and PPO's
deterministic success swings by tens of points between neighbouring evaluations, so the
single best of them is partly luck: a model that scored 32 of 32 may fly 84 of 100. The
evaluator therefore keeps the models of the ``train.select_top`` best evaluations in
``candidates/``; when training ends, each of them and the final model fly
``train.select_episodes`` episodes, the same ones for every model, and the best of those
becomes ``best/``. The selection episodes are seeded apart from both the periodic
evaluations and ``swarmkit eval``'s default episodes, so an evaluation with the latter
is not the data the model was picked on.
"""

from __future__ import annotations

import hashlib
import json
import shutil
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from swarmkit.core.files import write_json

EVAL_SEED_OFFSET = 10_000  # periodic evaluations' episodes: the run's seed + this
SELECTION_SEED_OFFSET = 20_000  # the selection's; `swarmkit eval` uses the seed itself


def score(metrics: dict[str, Any]) -> tuple[float, float]:
    """What ranks two evaluations: success rate, then the mean fraction of the track flown."""
    return (float(metrics["success_rate"]), float(metrics["track_fraction"]))


def rank(metrics: dict[str, Any]) -> tuple[tuple[float, float], int]:
    """How candidates are ordered: by score, and among equal scores the later model first."""
    return (score(metrics), int(metrics["timesteps"]))


@dataclass(frozen=True)
class Candidate:
    """A saved model: where it is, its training steps and the evaluation that ranked it."""

    path: Path  # folder with model.zip and, with normalization, vecnormalize.pkl
    timesteps: int
    metrics: dict[str, Any]


class Candidates:
    """The models of the ``keep`` best periodic evaluations, in ``run_dir/candidates/``.

    The folder is the whole state (one subfolder per model, named by its step count, with
    the evaluation's ``metrics.json``), so a resumed run goes on with the candidates of
    its first launch.
    """

    def __init__(self, run_dir: Path, keep: int) -> None:
        self.root = Path(run_dir) / "candidates"
        self.keep = int(keep)

    def all(self) -> list[Candidate]:
        """Every saved candidate, best first (later models first among equal scores)."""
        found = []
        for m in self.root.glob("[0-9]*/metrics.json") if self.root.is_dir() else []:
            metrics = json.loads(m.read_text())
            found.append(Candidate(m.parent, int(metrics["timesteps"]), metrics))
        return sorted(found, key=lambda c: rank(c.metrics), reverse=True)

    def offer(self, metrics: dict[str, Any], save) -> bool:
        """Keep the model just evaluated if it ranks among the ``keep`` best.

        ``save(folder)`` writes the model (and its normalization statistics) into
        ``folder``; it is only called when the model is kept. Returns whether it was.
        """
        if self.keep < 1:
            return False
        current = self.all()
        if len(current) >= self.keep and rank(metrics) <= rank(current[-1].metrics):
            return False
        # A resumed run evaluates again at step counts its first launch reached: both
        # models stay, in folders of their own.
        name = f"{int(metrics['timesteps']):012d}"
        folder, n = self.root / name, 1
        while folder.exists():
            folder, n = self.root / f"{name}-{n}", n + 1
        # Filled under a hidden name and renamed: a candidate folder is complete or absent.
        for stale in self.root.glob(".*.partial"):  # left by a killed run
            shutil.rmtree(stale, ignore_errors=True)
        partial = self.root / f".{folder.name}.partial"
        partial.mkdir(parents=True)
        save(partial)
        write_json(partial / "metrics.json", metrics)
        partial.rename(folder)
        for dropped in self.all()[self.keep :]:
            shutil.rmtree(dropped.path)
        return True


def select(
    run_dir: Path, plain: dict[str, Any], episodes: int, final: Path | None
) -> dict[str, Any] | None:
    """Fly every candidate, the ``final`` model folder and a ``best/`` that is neither on
    the same ``episodes`` selection episodes; make the best of them ``best/`` and write
    ``selection.json``.

    Returns the selection's record, or None when there was nothing to choose from.
    """
    from swarmkit.apps.evaluate import episodes_config, rollout, summarize
    from swarmkit.apps.runs import load_policy
    from swarmkit.core.env import SwarmVecEnv

    run_dir = Path(run_dir)
    options = [
        (f"candidate {c.timesteps}", c.path, c.timesteps, c.metrics)
        for c in Candidates(run_dir, 0).all()
    ]
    if final is not None and (final / "model.zip").exists():
        # Flown even when a candidate has its step count: an evaluation on the last step
        # of a rollout saves the model before that rollout's update.
        options.append(("final", final, _timesteps(final / "model.zip"), None))
    best = run_dir / "best"
    if (best / "model.zip").exists():
        known = {_digest(o[1] / "model.zip") for o in options}
        if _digest(best / "model.zip") not in known:
            # A best/ from before candidates were kept, or from an earlier selection.
            metrics = best / "metrics.json"
            periodic = json.loads(metrics.read_text()) if metrics.exists() else None
            options.append(("previous best", best, _timesteps(best / "model.zip"), periodic))
    if not options:
        return None
    cfg = episodes_config(plain, episodes, SELECTION_SEED_OFFSET)
    env = SwarmVecEnv(cfg)
    flown = []
    for label, folder, steps, periodic in options:
        act, _, _ = load_policy(run_dir, str(folder / "model.zip"), env)
        env.seed(cfg["seed"])  # the same episodes for every model
        m = summarize(rollout(env, act), env)
        m["timesteps"] = steps
        flown.append((label, folder, m, periodic))
        print(
            f"selection: {label} ({steps:,} steps): success {m['success_rate']:.3f}, "
            f"track fraction {m['track_fraction']:.3f} over {episodes} episodes"
        )
    label, folder, chosen, _ = max(flown, key=lambda f: rank(f[2]))
    chosen = {**chosen, "selected_on_episodes": int(episodes), "selected_from": label}
    _replace_best(run_dir, folder, chosen)
    record = {
        "episodes": int(episodes),
        "seed": cfg["seed"],
        "chosen": label,
        "options": [
            {
                "label": lab,
                "timesteps": m["timesteps"],
                "success_rate": m["success_rate"],
                "track_fraction": m["track_fraction"],
                "end_reasons": m["end_reasons"],
                "periodic_success_rate": p["success_rate"] if p else None,
            }
            for lab, _, m, p in flown
        ],
    }
    write_json(run_dir / "selection.json", record)
    print(f"selection: best/ is now the {label} model ({chosen['success_rate']:.3f})")
    return record


def _timesteps(model: Path) -> int:
    from swarmkit.apps.runs import load_model

    return int(load_model(model, "selection", device="cpu").num_timesteps)


def _digest(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


def _replace_best(run_dir: Path, folder: Path, metrics: dict[str, Any]) -> None:
    """Make ``best/`` the model in ``folder`` with ``metrics``."""

    def copy(into: Path) -> None:
        for name in ("model.zip", "vecnormalize.pkl"):
            if (folder / name).exists():
                shutil.copyfile(folder / name, into / name)

    install_best(run_dir, copy, metrics)


def install_best(run_dir: Path, save: Callable[[Path], None], metrics: dict[str, Any]) -> None:
    """Make ``best/`` what ``save(folder)`` writes plus ``metrics.json``, never half of two
    models: it is assembled in ``best.new/`` (``metrics.json`` last) and swapped in by
    renames, and :func:`restore_best` mends a swap that a kill cut short."""
    best, new, old = run_dir / "best", run_dir / "best.new", run_dir / "best.old"
    restore_best(run_dir)
    for stale in (new, old):
        shutil.rmtree(stale, ignore_errors=True)
    new.mkdir(parents=True)
    save(new)
    write_json(new / "metrics.json", metrics)
    if best.exists():
        best.rename(old)
    new.rename(best)
    shutil.rmtree(old, ignore_errors=True)


def restore_best(run_dir: Path) -> None:
    """Put back ``best/`` when a kill came between the two renames of :func:`install_best`:
    the complete new folder if it got that far, else the old one."""
    best, new, old = run_dir / "best", run_dir / "best.new", run_dir / "best.old"
    if best.exists():
        return
    if (new / "metrics.json").exists():
        new.rename(best)
    elif old.exists():
        old.rename(best)

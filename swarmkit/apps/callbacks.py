"""Training callbacks: per-term reward logging, evaluation with the best model kept, checkpoints, a
curriculum over the world's generator parameters and a progress bar. Recording and
logging live here, not inside the training loop.
"""

from __future__ import annotations

import json
import os
import time
from collections.abc import Sequence
from pathlib import Path

import numpy as np
from stable_baselines3.common.callbacks import BaseCallback

from swarmkit.apps.selection import Candidates, install_best, score
from swarmkit.apps.train import CurriculumParams
from swarmkit.core.env import SwarmVecEnv
from swarmkit.core.episode import END_REASONS, RUNNING, SUCCESS
from swarmkit.core.errors import ConfigError
from swarmkit.core.files import append_line


def swarm_env(vec_env) -> SwarmVecEnv:
    """The SwarmVecEnv under any stack of SB3 VecEnv wrappers."""
    env = vec_env
    while not isinstance(env, SwarmVecEnv):
        env = env.venv
    return env


class SwarmMetrics(BaseCallback):
    """Logs the mean of every weighted reward term (``reward/<term>``) and how episodes end."""

    def _on_training_start(self) -> None:
        self.env = swarm_env(self.training_env)
        self._clear()

    def _clear(self) -> None:
        self.term_sums = {name: 0.0 for name in self.env.rewards.names}
        self.samples = 0
        self.ends = np.zeros(len(END_REASONS), dtype=np.int64)
        self.counts_before = self.env.reset_strategy.counts()

    def _on_step(self) -> bool:
        for name, value in self.env.reward_term_values().items():
            self.term_sums[name] += float(value.sum())
        self.samples += self.env.num_envs
        if len(self.env.done_reasons):
            self.ends += np.bincount(self.env.done_reasons, minlength=len(END_REASONS))
        return True

    def _on_rollout_end(self) -> None:
        if self.samples:
            for name, total in self.term_sums.items():
                self.logger.record(f"reward/{name}", total / self.samples)
        episodes = int(self.ends.sum())
        if episodes:
            for code, name in enumerate(END_REASONS):
                if code != RUNNING:
                    self.logger.record(f"episodes/{name}", self.ends[code] / episodes)
            self.logger.record("episodes/count", episodes)
            for name, count in self.env.reset_strategy.counts().items():
                started = count - self.counts_before.get(name, 0)
                self.logger.record(f"episodes/{name}", started / episodes)
        self._clear()


class MarginSchedule(BaseCallback):
    """Moves the training env's collision margin linearly from ``start`` to ``final`` (m)
    while training goes through ``span``, a pair of fractions of ``total_timesteps``;
    before ``span[0]`` it is ``start``, after ``span[1]`` ``final``. Set before every
    rollout, from the model's step count (so a resumed run goes on where it was), and
    logged as ``train/collision_margin``.
    """

    def __init__(
        self, start: float, final: float, span: Sequence[float], total_timesteps: int
    ) -> None:
        super().__init__()
        self.start, self.final = float(start), float(final)
        self.begin, self.end = float(span[0]), float(span[1])
        self.total = int(total_timesteps)

    def margin_at(self, timesteps: int) -> float:
        x = timesteps / self.total
        if x <= self.begin:
            return self.start
        if x >= self.end:
            return self.final
        return self.start + (self.final - self.start) * (x - self.begin) / (self.end - self.begin)

    def _on_rollout_start(self) -> None:
        margin = self.margin_at(self.model.num_timesteps)
        swarm_env(self.training_env).set_collision_margin(margin)
        self.logger.record("train/collision_margin", margin)

    def _on_step(self) -> bool:
        return True


class Curriculum(BaseCallback):
    """Moves a world generator parameter through ``params.stages`` as training succeeds.

    The training env flies stage 0 (a resumed run: the stage it had reached at its
    checkpoint). Once the success rate of the last ``window`` finished training episodes
    (worlds that ended; success: every agent through every waypoint) reaches
    ``promote_at``, the next stage begins and its window starts empty: layouts and tracks
    drawn from then on use it, those being flown finish as they are. Each promotion is
    written to ``<run_dir>/curriculum.json`` (replaced atomically) with the step count
    at which it happened. Logged at every rollout's end: ``curriculum/stage``,
    ``curriculum/<param>`` (a range's midpoint; ``<param>_low`` and ``<param>_high`` too)
    and ``curriculum/success``, the window's success rate.
    """

    def __init__(
        self,
        params: CurriculumParams,
        env: SwarmVecEnv,
        run_dir: Path | None = None,
        timesteps: int = 0,
    ) -> None:
        super().__init__()
        self.params = params
        self.env = env
        # Every stage is checked now (fields, array sizes, a trial draw), not when reached.
        for i, value in enumerate(params.stages):
            env.scene.check_param(params.param, value, f"train.curriculum.stages[{i}]")
        self.file = None if run_dir is None else Path(run_dir) / "curriculum.json"
        self.promotions = self._restore(int(timesteps))  # [timesteps, stage] of each stage
        self.window = np.zeros(params.window, dtype=bool)  # ring buffer of episode successes
        self.filled = 0  # episodes in the window since the stage began, up to its size
        self.next_slot = 0
        self._enter(self.promotions[-1][1])

    @property
    def stage(self) -> int:
        return int(self.promotions[-1][1])

    def describe(self) -> str:
        p = self.params
        value = p.stages[self.stage]
        return f"stage {self.stage} of {len(p.stages)}, {p.param}={value}"

    def success_rate(self) -> float | None:
        """Success rate of the episodes in the window, None before any."""
        if self.filled == 0:
            return None
        return float(self.window[: self.filled].mean())

    def record(self, successes: np.ndarray) -> bool:
        """Count finished episodes (True: success); returns whether the stage moved on."""
        successes = np.asarray(successes, dtype=bool)[-len(self.window) :]
        n = len(successes)
        if n == 0:
            return False
        slots = (self.next_slot + np.arange(n)) % len(self.window)
        self.window[slots] = successes
        self.next_slot = int((self.next_slot + n) % len(self.window))
        self.filled = min(self.filled + n, len(self.window))
        last = self.stage == len(self.params.stages) - 1
        if last or self.filled < len(self.window):
            return False
        if self.window.mean() < self.params.promote_at:
            return False
        self.promotions.append([int(self.num_timesteps), self.stage + 1])
        self._enter(self.stage)
        # Stored checkpoints hold the last stage's tracks, and their layout seeds would
        # draw this stage's layouts around states saved in the last one's.
        self.env.reset_strategy.clear()
        self._save()
        return True

    def _enter(self, stage: int) -> None:
        p = self.params
        self.env.scene.set_param(p.param, p.stages[stage], f"train.curriculum.stages[{stage}]")
        self.window[:] = False
        self.filled = 0
        self.next_slot = 0

    def _restore(self, timesteps: int) -> list[list[int]]:
        """The promotions up to ``timesteps`` of a resumed run, else stage 0 from step 0."""
        if self.file is None or not self.file.exists():
            return [[0, 0]]
        saved = json.loads(self.file.read_text())
        p = self.params
        if saved.get("param") != p.param or saved.get("stages") != list(p.stages):
            raise ConfigError(
                f"train.curriculum: {self.file} moves {saved.get('param')} through "
                f"{saved.get('stages')}; this run is configured with {p.param} through "
                f"{list(p.stages)}: resume with the run's own curriculum"
            )
        # A checkpoint earlier than the last promotions trains that stretch again.
        kept = [list(map(int, e)) for e in saved["promotions"] if int(e[0]) <= timesteps]
        return kept or [[0, 0]]

    def _save(self) -> None:
        if self.file is None:
            return
        p = self.params
        data = {"param": p.param, "stages": list(p.stages), "promotions": self.promotions}
        tmp = self.file.with_name(self.file.name + ".tmp")
        tmp.write_text(json.dumps(data, indent=2))
        os.replace(tmp, self.file)  # a run killed meanwhile keeps the old file whole

    def _on_training_start(self) -> None:
        self._save()  # a resumed run drops the promotions after its checkpoint

    def _on_step(self) -> bool:
        reasons = self.env.done_reasons
        if len(reasons):
            self.record(reasons == SUCCESS)
        return True

    def _on_rollout_end(self) -> None:
        p = self.params
        value = p.stages[self.stage]
        self.logger.record("curriculum/stage", self.stage)
        if isinstance(value, (list, tuple)):
            low, high = float(value[0]), float(value[1])
            self.logger.record(f"curriculum/{p.param}", 0.5 * (low + high))
            self.logger.record(f"curriculum/{p.param}_low", low)
            self.logger.record(f"curriculum/{p.param}_high", high)
        else:
            self.logger.record(f"curriculum/{p.param}", float(value))
        rate = self.success_rate()
        if rate is not None:
            self.logger.record("curriculum/success", rate)


class Evaluator(BaseCallback):
    """Deterministic evaluation every ``every`` agent-steps; keeps the best model.

    Deterministic evaluation of a shared policy can collapse where the stochastic one
    succeeds (every agent aiming at the same point), and PPO's success can drop sharply
    between updates, so the model kept for use is the best evaluated one, not the last;
    the models of the ``keep_top`` best evaluations are kept as candidates for the
    selection at the end of training (:mod:`swarmkit.apps.selection`).
    With ``stop_success``, training stops after the first evaluation whose success rate
    reaches it.
    """

    def __init__(
        self,
        eval_env: SwarmVecEnv,
        run_dir: Path,
        every: int,
        plot_every: int,
        stop_success: float | None = None,
        keep_top: int = 0,
    ) -> None:
        super().__init__()
        self.candidates = Candidates(run_dir, keep_top)
        self.stop_success = stop_success
        self.eval_env = eval_env
        self.run_dir = Path(run_dir)
        self.every = every
        self.plot_every = plot_every
        self.next_at = 0
        self.count = 0
        self.best: tuple[float, float] = (-1.0, -1.0)
        best_file = self.run_dir / "best" / "metrics.json"
        if best_file.exists():
            m = json.loads(best_file.read_text())
            self.best = score(m)

    def _on_training_start(self) -> None:
        self.next_at = (self.num_timesteps // self.every + 1) * self.every

    def _on_step(self) -> bool:
        if self.num_timesteps >= self.next_at:
            self.next_at += self.every
            m = self.evaluate()
            if self.stop_success is not None and m["success_rate"] >= self.stop_success:
                print(
                    f"stopping at {self.num_timesteps} steps: evaluation success "
                    f"{m['success_rate']:.3f} >= train.stop_success={self.stop_success}"
                )
                return False
        return True

    def policy(self):
        venv = self.model.get_env()

        def act(obs: np.ndarray) -> np.ndarray:
            if hasattr(venv, "normalize_obs"):
                obs = venv.normalize_obs(obs)
            return self.model.predict(obs, deterministic=True)[0]

        return act

    def evaluate(self) -> dict:
        from swarmkit.apps.evaluate import rollout, summarize
        from swarmkit.apps.plots import plot_paths

        # The same episodes at every evaluation, so their scores compare models only.
        self.eval_env.seed(self.eval_env.seed_value)
        ep = rollout(self.eval_env, self.policy())
        m = summarize(ep, self.eval_env)
        m["timesteps"] = int(self.num_timesteps)
        for key in ("success_rate", "track_fraction", "order_mean", "speed_mean_m_s"):
            if m[key] is not None:  # order: None for a single agent
                self.logger.record(f"eval/{key}", m[key])
        if m["completion_time_s"]["mean"] is not None:
            self.logger.record("eval/completion_time_s", m["completion_time_s"]["mean"])
        if m["inter_agent_distance_m"] is not None:
            distance = m["inter_agent_distance_m"]["mean"]
            self.logger.record("eval/inter_agent_distance_mean", distance)
        if m["obstacle_clearance_m"] is not None:
            self.logger.record("eval/obstacle_clearance_min", m["obstacle_clearance_m"]["min"])
        for name, n in m["end_reasons"].items():
            self.logger.record(f"eval/end_{name}", n / m["episodes"])
        append_line(self.run_dir / "eval_history.jsonl", json.dumps(m))
        self.count += 1
        if self.plot_every and self.count % self.plot_every == 0:
            plots = self.run_dir / "plots"
            plots.mkdir(exist_ok=True)
            plot_paths(
                self.eval_env.world,
                ep,
                0,
                plots / f"paths_{self.num_timesteps:012d}.png",
                title=f"{self.num_timesteps:,} steps: {END_REASONS[ep.reason[0]]}",
            )
        if score(m) > self.best:
            self.best = score(m)
            install_best(self.run_dir, self._save, m)
        self.candidates.offer(m, self._save)
        self.last = m
        return m

    def _save(self, folder: Path) -> None:
        save_pair(self.model, folder / "model.zip", folder / "vecnormalize.pkl")


def save_pair(model, model_path: Path, stats_path: Path) -> None:
    """The model and, when training normalizes, its statistics, each file atomically.

    The statistics go first: a model file is then never beside statistics older than
    itself, which would fly it on wrongly scaled observations.
    """
    from swarmkit.apps.runs import save_model, save_stats

    venv = model.get_vec_normalize_env()
    if venv is not None:
        save_stats(venv, stats_path)
    save_model(model, model_path)


class Checkpoints(BaseCallback):
    """Saves ``model_<steps>_steps.zip`` and ``model_vecnormalize_<steps>_steps.pkl`` into
    ``folder`` every ``every`` calls (one call per step of all envs), the names that
    ``swarmkit train resume=`` and ``checkpoint=latest`` look for.

    SB3's ``CheckpointCallback`` writes the model first and in place: a kill between its
    two files or during either leaves a checkpoint that resumes with the wrong
    statistics or not at all.
    """

    def __init__(self, folder: Path, every: int) -> None:
        super().__init__()
        self.folder = Path(folder)
        self.every = int(every)

    def _on_step(self) -> bool:
        if self.n_calls % self.every == 0:
            n = self.num_timesteps
            save_pair(
                self.model,
                self.folder / f"model_{n}_steps.zip",
                self.folder / f"model_vecnormalize_{n}_steps.pkl",
            )
        return True


class WallClockLimit(BaseCallback):
    """Stops training once ``minutes`` of wall-clock time have passed since it started.

    The learning rate still follows its schedule over ``train.total_timesteps``, so a run
    stopped early has not annealed it all the way.
    """

    def __init__(self, minutes: float) -> None:
        super().__init__()
        self.minutes = minutes
        self.start: float | None = None

    def _on_training_start(self) -> None:
        # Once: an imitation phase and the PPO after it share one budget.
        if self.start is None:
            self.start = time.time()

    def _on_step(self) -> bool:
        elapsed = (time.time() - self.start) / 60.0
        if elapsed < self.minutes:
            return True
        print(
            f"stopping at {self.num_timesteps} steps: {elapsed:.1f} min of wall-clock time "
            f"reached train.max_minutes={self.minutes}"
        )
        return False


class ProgressBar(BaseCallback):
    """A progress bar with steps, samples per second and the recent success rate."""

    def __init__(self, total: int) -> None:
        super().__init__()
        self.total = total
        self.bar = None

    def _on_training_start(self) -> None:
        from tqdm.auto import tqdm

        if self.bar is not None:  # PPO after an imitation phase: the same bar goes on
            return

        self.bar = tqdm(
            total=self.total,
            initial=self.num_timesteps,
            unit="step",
            unit_scale=True,
            mininterval=2.0,
            smoothing=0.1,
        )
        self.last_n = self.num_timesteps
        self.last_t = time.time()

    def _on_step(self) -> bool:
        self.bar.update(self.num_timesteps - self.last_n)
        self.last_n = self.num_timesteps
        now = time.time()
        if now - self.last_t > 2.0:
            self.last_t = now
            success = self.model.ep_success_buffer
            rate = float(np.mean(success)) if len(success) else float("nan")
            self.bar.set_postfix(success=f"{rate:.2f}", refresh=False)
        return True

    def _on_training_end(self) -> None:
        self.bar.close()

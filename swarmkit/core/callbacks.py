"""Training callbacks: per-term reward logging, evaluation with the best model kept,
and a progress bar. Recording and logging live here, not inside the training loop.
"""

from __future__ import annotations

import json
import time
from collections.abc import Sequence
from pathlib import Path

import numpy as np
from stable_baselines3.common.callbacks import BaseCallback

from swarmkit.core.env import SwarmVecEnv
from swarmkit.core.episode import END_REASONS, RUNNING
from swarmkit.core.selection import Candidates, score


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


class Evaluator(BaseCallback):
    """Deterministic evaluation every ``every`` agent-steps; keeps the best model.

    Deterministic evaluation of a shared policy can collapse where the stochastic one
    succeeds (every agent aiming at the same point), and PPO's success can drop sharply
    between updates, so the model kept for use is the best evaluated one, not the last;
    the models of the ``keep_top`` best evaluations are kept as candidates for the
    selection at the end of training (:mod:`swarmkit.core.selection`).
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
        from swarmkit.core.evaluate import rollout, summarize
        from swarmkit.core.plots import plot_paths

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
        with open(self.run_dir / "eval_history.jsonl", "a") as f:
            f.write(json.dumps(m) + "\n")
        self.count += 1
        if self.plot_every and self.count % self.plot_every == 0:
            plots = self.run_dir / "plots"
            plots.mkdir(exist_ok=True)
            plot_paths(
                self.eval_env.world,
                self.eval_env.track,
                ep.positions[: ep.length[0] + 1, 0],
                plots / f"paths_{self.num_timesteps:012d}.png",
                title=f"{self.num_timesteps:,} steps: {END_REASONS[ep.reason[0]]}",
            )
        if score(m) > self.best:
            self.best = score(m)
            best = self.run_dir / "best"
            best.mkdir(exist_ok=True)
            self._save(best)
            (best / "metrics.json").write_text(json.dumps(m, indent=2))
        self.candidates.offer(m, self._save)
        self.last = m
        return m

    def _save(self, folder: Path) -> None:
        self.model.save(str(folder / "model.zip"))
        venv = self.model.get_env()
        if hasattr(venv, "save"):
            venv.save(str(folder / "vecnormalize.pkl"))


class WallClockLimit(BaseCallback):
    """Stops training once ``minutes`` of wall-clock time have passed since it started.

    The learning rate still follows its schedule over ``train.total_timesteps``, so a run
    stopped early has not annealed it all the way.
    """

    def __init__(self, minutes: float) -> None:
        super().__init__()
        self.minutes = minutes

    def _on_training_start(self) -> None:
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

    def _on_training_start(self) -> None:
        from tqdm.auto import tqdm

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

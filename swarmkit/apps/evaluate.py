"""Evaluation: seeded episodes of a policy or a scripted controller, and their metrics.

``swarmkit eval run=<run dir> [episodes=100] [overrides]`` loads a trained policy
(deterministic actions; ``policy=onnx`` flies its export, ``policy=<file.onnx>`` a file);
``swarmkit eval controller=<name>`` flies a controller plugin on the same episodes.
All print a table and write ``eval.json`` and the relative distance / order plots of
the thesis's Fig. 5.6 and 5.7.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from swarmkit.apps.metrics import order, pairwise_distances, track_progress
from swarmkit.core.env import SwarmVecEnv
from swarmkit.core.episode import END_REASONS, SUCCESS
from swarmkit.core.files import atomic_path, write_json


@dataclass
class Episodes:
    """The first episode of every world of an env, recorded step by step."""

    positions: np.ndarray  # (T + 1, W, A, 3), NaN after the episode's end, m
    velocities: np.ndarray  # (T + 1, W, A, 3), m/s
    length: np.ndarray  # (W,) steps
    reason: np.ndarray  # (W,) end reason codes
    waypoints_passed: np.ndarray  # (W, A)
    dt: float
    # Each world's track and layout as its episode began (worlds may draw new ones when
    # they reset): Scene.snapshot's arrays; episodes made elsewhere get the env's own.
    scene: dict[str, np.ndarray] | None = None
    # (W,) smallest obstacle distance of an agent centre in the episode, m
    clearance: np.ndarray | None = None

    @property
    def n(self) -> int:
        return len(self.length)

    def track(self, w: int) -> tuple[np.ndarray, np.ndarray]:
        """World ``w``'s start centre (3,) and waypoints (k, 3) in its episode."""
        k = int(self.scene["n_waypoints"][w])
        return self.scene["start_centre"][w], self.scene["wp_position"][w, :k]


def episodes_config(plain: Mapping[str, Any], episodes: int, seed_offset: int = 0) -> dict:
    """``plain`` for ``episodes`` evaluated episodes: one world each, every one starting at
    the track's start, seeded ``seed_offset`` away from the run's seed."""
    cfg = dict(plain)
    cfg["env"] = {**plain.get("env", {}), "n_worlds": int(episodes)}
    cfg["reset"] = {"name": "start"}
    cfg["seed"] = int(plain.get("seed", 0)) + int(seed_offset)
    return cfg


def rollout(
    env: SwarmVecEnv, act: Callable[[np.ndarray], np.ndarray], max_steps: int | None = None
) -> Episodes:
    """Run every world of ``env`` through one episode with ``act(obs) -> actions``."""
    W, A = env.n_worlds, env.n_agents
    T = int(max_steps or env.params.max_steps)
    pos = np.full((T + 1, W, A, 3), np.nan, dtype=np.float32)
    vel = np.full((T + 1, W, A, 3), np.nan, dtype=np.float32)
    obs = env.reset()
    pos[0], vel[0] = env.positions, env.velocities
    worlds = np.arange(W)
    scene = env.scene.snapshot(worlds)
    clearance = env.worlds.obstacle_distance(worlds, env.positions).min(axis=1)
    running = np.ones(W, dtype=bool)
    length = np.zeros(W, dtype=np.int64)
    reason = np.zeros(W, dtype=np.int64)
    passed = np.zeros((W, A), dtype=np.int64)
    for t in range(T):
        obs, _, _ = env.step_arrays(act(obs))
        # The episode kernel's obstacle distance of each agent, before any reset.
        np.minimum(clearance, np.where(running, env.esdf.min(axis=1), np.inf), out=clearance)
        state = env.state.copy()
        done = env.done_worlds
        state[done] = env.terminal_state
        pos[t + 1, running] = state[running, :, 0:3]
        vel[t + 1, running] = state[running, :, 3:6]
        first = done[running[done]]
        if len(first):
            keep = running[done]
            length[first] = env.done_steps[keep]
            reason[first] = env.done_reasons[keep]
            passed[first] = env.done_waypoints[keep]
            running[first] = False
        if not running.any():
            break
    return Episodes(pos, vel, length, reason, passed, env.params.dt, scene, clearance)


def summarize(ep: Episodes, env: SwarmVecEnv, log: bool = False) -> dict[str, Any]:
    """The evaluation metrics of the thesis's chapter 5 over recorded episodes.

    With ``log``, ``episodes`` lists every episode (its world, layout and track seeds,
    track, end and progress) and ``n_episodes`` counts them; otherwise ``episodes`` is the
    count.
    """
    if ep.scene is None:  # episodes recorded elsewhere: the env's worlds as they are now
        ep.scene = env.scene.track_arrays(np.arange(ep.n))
        ep.scene["layout_seed"] = env.worlds.layout_seed[: ep.n].copy()
    if ep.clearance is None:
        worlds = np.arange(ep.n)
        ep.clearance = np.array(
            [
                np.nanmin(env.worlds.obstacle_distance(
                    worlds[w : w + 1], ep.positions[: ep.length[w] + 1, w].astype(np.float64)
                    .reshape(1, -1, 3)
                ))
                for w in worlds
            ]
        )  # fmt: skip
    n_wp = ep.scene["n_waypoints"]
    K = int(n_wp.max())
    success = ep.reason == SUCCESS
    times = ep.length[success] * ep.dt
    final = np.stack([ep.positions[ep.length[w], w] for w in range(ep.n)]).astype(np.float64)
    progress = np.stack(
        [track_progress(final[w], ep.waypoints_passed[w], *ep.track(w)) for w in range(ep.n)]
    )
    lengths = np.array([track_length(*ep.track(w)) for w in range(ep.n)])
    dists, orders, speeds, per_episode_mean = [], [], [], []
    # Clearance to the obstacles: the distance of the agent's centre less its body's radius
    # (below 0 is a collision when the env has no collision margin). None without obstacles.
    obstacles = env.world.has_obstacles or env.worlds.per_world
    closest = ep.clearance - env.params.agent_radius  # each episode's smallest clearance, m
    for w in range(ep.n):
        T = ep.length[w] + 1
        p, v = ep.positions[:T, w].astype(np.float64), ep.velocities[:T, w].astype(np.float64)
        if env.n_agents > 1:
            d = pairwise_distances(p)
            dists.append(d.ravel())
            per_episode_mean.append(float(d.mean()))
            orders.append(order(v))
        speeds.append(np.linalg.norm(v, axis=-1).ravel())
    d_all = np.concatenate(dists) if dists else None  # None: one agent, no pairs
    o_all = np.concatenate(orders) if orders else None
    counts = {name: int((ep.reason == code).sum()) for code, name in enumerate(END_REASONS) if code}
    random = bool((ep.scene["track_seed"] >= 0).any())
    track = env.track
    metrics = {
        "episodes": int(ep.n),
        "success_rate": float(success.mean()),
        # Of the episodes whose track has a k-th waypoint, those where every agent passed it.
        "waypoint_pass_rate": [
            float((ep.waypoints_passed[n_wp > k] > k).all(axis=1).mean()) for k in range(K)
        ],
        "end_reasons": counts,
        "completion_time_s": {
            "mean": float(times.mean()) if len(times) else None,
            "median": float(np.median(times)) if len(times) else None,
        },
        "track_fraction": float(progress.mean()),
        "inter_agent_distance_m": {
            "min": float(np.nanmin(d_all)),
            "mean": float(np.nanmean(d_all)),
            "max": float(np.nanmax(d_all)),
            "episode_mean_range": [float(min(per_episode_mean)), float(max(per_episode_mean))],
        }
        if d_all is not None
        else None,
        "obstacle_clearance_m": {
            "min": float(closest.min()),
            "successful_episodes_median": float(np.median(closest[success]))
            if success.any()
            else None,
        }
        if obstacles
        else None,
        "order_mean": float(np.nanmean(o_all)) if o_all is not None else None,
        "speed_mean_m_s": float(np.nanmean(np.concatenate(speeds))),
        "collision_radius_m": env.collision_radius,
        "track": {
            "name": "random" if random else track.name,
            "length_m": float(lengths.mean()) if random else track.length,
            "waypoints": [int(n_wp.min()), K] if random else K,
        },
        "layouts": "per_world" if env.worlds.per_world else "shared",
        "n_agents": env.n_agents,
    }
    if log:
        metrics["n_episodes"] = metrics.pop("episodes")
        metrics["episodes"] = episode_log(ep, env, closest, lengths)
    return metrics


def track_length(start: np.ndarray, waypoints: np.ndarray) -> float:
    """Polyline length from the start centre through every waypoint, m."""
    pts = np.vstack([start[None], waypoints])
    return float(np.linalg.norm(np.diff(pts, axis=0), axis=1).sum())


def episode_log(
    ep: Episodes, env: SwarmVecEnv, closest: np.ndarray, lengths: np.ndarray
) -> list[dict[str, Any]]:
    """One entry per episode: where it was flown (layout and track) and how it ended."""
    s = ep.scene
    out = []
    for w in range(ep.n):
        k = int(s["n_waypoints"][w])
        entry: dict[str, Any] = {
            "world": w,
            "layout_seed": int(s["layout_seed"][w]) if s["layout_seed"][w] >= 0 else None,
            "track_seed": int(s["track_seed"][w]) if s["track_seed"][w] >= 0 else None,
            "end_reason": END_REASONS[int(ep.reason[w])],
            "time_s": round(float(ep.length[w] * ep.dt), 4),
            "waypoints_passed": ep.waypoints_passed[w].tolist(),
            "obstacle_clearance_m": round(float(closest[w]), 4),
        }
        if s["track_seed"][w] >= 0:
            entry["track"] = {
                "length_m": round(float(lengths[w]), 3),
                "starts": np.round(s["starts"][w], 4).tolist(),
                "start_yaw": round(float(s["start_yaw"][w]), 5),
                "waypoints": [
                    {
                        "position": np.round(s["wp_position"][w, i], 4).tolist(),
                        "normal": np.round(s["wp_normal"][w, i], 5).tolist(),
                        "radius": float(s["wp_radius"][w, i]),
                    }
                    for i in range(k)
                ],
            }
        else:
            entry["track"] = env.track.name
        out.append(entry)
    return out


def plot_distance_and_order(ep: Episodes, path: Path, episodes: int = 3) -> None:
    """Fig. 5.6/5.7 style: pairwise distances and the order over time, a few episodes."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    n = min(episodes, ep.n)
    fig, axes = plt.subplots(2, n, figsize=(4.5 * n, 6), squeeze=False, sharex="col")
    for c in range(n):
        T = ep.length[c] + 1
        t = np.arange(T) * ep.dt
        p = ep.positions[:T, c].astype(np.float64)
        v = ep.velocities[:T, c].astype(np.float64)
        if p.shape[1] > 1:
            d = pairwise_distances(p)
            axes[0, c].plot(t, d, lw=0.8, alpha=0.6)
            axes[0, c].plot(t, d.min(1), "k-", lw=1.2, label="min")
            axes[0, c].plot(t, d.mean(1), "k--", lw=1.2, label="mean")
            axes[1, c].plot(t, order(v), "C0-")
        axes[0, c].set_title(f"episode {c}: {END_REASONS[ep.reason[c]]}")
        axes[0, c].set_ylabel("distance between agents [m]")
        axes[1, c].set_ylabel("order [-]")
        axes[1, c].set_ylim(-1.05, 1.05)
        axes[1, c].set_xlabel("time [s]")
        axes[0, c].legend(loc="upper right", fontsize=8)
    fig.tight_layout()
    with atomic_path(path) as tmp:
        fig.savefig(tmp, dpi=110)
    plt.close(fig)


def print_table(metrics: dict[str, Any], title: str) -> None:
    from rich.console import Console
    from rich.table import Table

    table = Table(title=title)
    table.add_column("metric")
    table.add_column("value", justify="right")
    d = metrics["inter_agent_distance_m"] or {"min": None, "mean": None, "max": None}
    ct = metrics["completion_time_s"]

    def fmt(x: float | None, f: str = ".3f") -> str:
        return "-" if x is None else format(x, f)

    rows = [
        ("episodes", str(metrics.get("n_episodes", metrics["episodes"]))),
        ("success rate", fmt(metrics["success_rate"])),
        ("waypoint pass rates", " ".join(fmt(r, ".2f") for r in metrics["waypoint_pass_rate"])),
        *[(f"ended by {k}", str(v)) for k, v in metrics["end_reasons"].items()],
        (
            "completion time mean / median [s]",
            f"{fmt(ct['mean'], '.2f')} / {fmt(ct['median'], '.2f')}",
        ),
        ("track fraction flown", fmt(metrics["track_fraction"])),
        (
            "inter-agent distance min / mean / max [m]",
            f"{fmt(d['min'], '.2f')} / {fmt(d['mean'], '.2f')} / {fmt(d['max'], '.2f')}",
        ),
        *(
            [
                (
                    "closest obstacle clearance, min / median of successes [m]",
                    f"{fmt(c['min'], '.2f')} / {fmt(c['successful_episodes_median'], '.2f')}",
                )
            ]
            if (c := metrics.get("obstacle_clearance_m"))
            else []
        ),
        ("order (eq. 5.1) mean", fmt(metrics["order_mean"])),
        ("speed mean [m/s]", fmt(metrics["speed_mean_m_s"])),
        ("collision radius [m]", fmt(metrics["collision_radius_m"])),
    ]
    from rich.markup import escape

    for k, v in rows:
        table.add_row(escape(k), v)
    Console().print(table)


def write_report(
    ep: Episodes, env: SwarmVecEnv, out_dir: Path, title: str, extra: dict | None = None
) -> dict:
    metrics = summarize(ep, env, log=True)
    metrics.update(extra or {})
    out_dir.mkdir(parents=True, exist_ok=True)
    write_json(out_dir / "eval.json", metrics)
    plot_distance_and_order(ep, out_dir / "distance_order.png")
    print_table(metrics, title)
    print(f"wrote {out_dir / 'eval.json'} and {out_dir / 'distance_order.png'}")
    return metrics


# -- the command -------------------------------------------------------------------


def eval_command(args: list[str]) -> int:
    """``swarmkit eval run=<run dir> | controller=<name> [episodes=100] [overrides]``."""
    from swarmkit.apps.cli import run_hydra_app
    from swarmkit.apps.export import expand_policy
    from swarmkit.apps.overrides import Rule, refuse_unhonoured
    from swarmkit.apps.runs import TEST_OVERRIDES, TRAINING_ONLY, expand_run

    of_run = [Rule("hydra.run.dir", "the evaluation of a run goes into <run dir>/eval/<time>")]
    extra = of_run if any(a.startswith("run=") for a in args) else []
    suite = any(a.startswith("suite=") for a in args)
    if suite:
        from swarmkit.apps.suite import SUITE_RULES

        extra = [*extra, *SUITE_RULES]
    refuse_unhonoured("eval", args, extra)
    run_dir, args = expand_run(args, "run", TEST_OVERRIDES, TRAINING_ONLY)
    if suite:
        from swarmkit.apps.suite import run_suite

        return run_suite(args, run_dir)
    args = expand_policy(args)
    # The evaluation of a run has its folder inside the run it evaluates.
    under = Path(run_dir) / "eval" if run_dir is not None else Path("runs") / "eval"
    return run_hydra_app("eval", _eval_task, args, folder_under=under)


def _eval_task(cfg: Any) -> None:
    from hydra.core.hydra_config import HydraConfig

    from swarmkit.apps.export import policy_config
    from swarmkit.apps.runs import actor, check_actor, check_episodes
    from swarmkit.core.env import to_plain

    plain = policy_config(to_plain(cfg))
    check_actor(plain, "eval")
    episodes = check_episodes(plain, 100)
    plain = episodes_config(plain, episodes)  # every episode starts at the track's start
    env = SwarmVecEnv(plain)
    act, title, extra = actor(plain, env, "eval")
    ep = rollout(env, act)
    out_dir = Path(HydraConfig.get().runtime.output_dir)
    write_report(ep, env, out_dir, f"{title} on {describe_worlds(env)}", extra)


def describe_worlds(env: SwarmVecEnv) -> str:
    """The world, layouts and track an env flies, for titles."""
    layouts = ", a layout per world" if env.worlds.per_world else ""
    track = "random tracks" if env.track is None else f"track {env.track.name}"
    return f"{env.world.name}{layouts}, {track}"

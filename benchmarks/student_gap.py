"""Where a trained policy departs from its teacher, and where its episodes end.

``python benchmarks/student_gap.py --run <run dir> [--case columns] [--episodes 100]
[--teacher planner]`` flies the run on one case of ``suite=heldout`` (the episodes
``swarmkit eval run=<run dir> suite=heldout`` flies, the run's own config pinned as
there) and asks the teacher for its action in every state the policy flies into, the
labels DAgger would give there. It prints:

- success by the number of waypoints on the episode's track;
- per action entry, the variance of the policy's actions and of the teacher's labels
  in the same states, and their correlation;
- the squared action error against the teacher (summed over the action's entries) by
  track segment, and with the swarm together (every agent flying to the same
  waypoint) or split across two, for the agents ahead and those behind;
- for each failed episode, its end, when, and the segment of every agent.

Segment k is the flight to waypoint k; an agent through all n waypoints is on segment
n + 1, holding.
"""

from __future__ import annotations

import argparse
from collections import Counter
from dataclasses import dataclass
from pathlib import Path

import numpy as np


@dataclass
class Flight:
    """One episode per world, step by step (T steps, W worlds, A agents)."""

    dt: float  # s, control step
    n_waypoints: np.ndarray  # (W,) waypoints on each world's track
    segment: np.ndarray  # (T, W, A) index of the waypoint each agent flies to
    error: np.ndarray  # (T, W, A) squared action error against the teacher
    own: np.ndarray  # (N, action size) the policy's actions of running worlds
    labels: np.ndarray  # (N, action size) the teacher's for the same states
    alive: np.ndarray  # (T, W) the world's episode still running
    reason: np.ndarray  # (W,) end reason
    end_step: np.ndarray  # (W,)
    end_segments: np.ndarray  # (W, A) waypoints each agent had passed at the end


def fly(run: Path, case: str, episodes: int, teacher: str) -> Flight:
    """The policy's flight of ``case``, step by step, with the teacher's labels."""
    import swarmkit.controllers  # noqa: F401  (registers the controller plugins)
    from swarmkit.apps.evaluate import episodes_config, rollout
    from swarmkit.apps.export import Trained
    from swarmkit.apps.runs import TEST_OVERRIDES, TRAINING_ONLY, actor, expand_run
    from swarmkit.apps.suite import episodes_of_case, load_suite
    from swarmkit.core.env import SwarmVecEnv
    from swarmkit.core.registry import CONTROLLERS

    run_dir, rest = expand_run([f"run={run}"], "run", TEST_OVERRIDES, TRAINING_ONLY)
    _, common, cases = load_suite("heldout")
    if case not in cases:
        raise SystemExit(f"--case {case}: not a case of suite=heldout ({', '.join(cases)})")
    plain, _ = episodes_of_case(rest, common, cases[case], Trained.of_run(run_dir))
    env = SwarmVecEnv(episodes_config(plain, episodes))
    act, _, _ = actor(plain, env, "eval")
    labeller = CONTROLLERS.build(teacher, {}, "teacher", env=env)
    W, A = env.n_worlds, env.n_agents
    segment, owns, labels = [], [], []

    def act_and_label(obs: np.ndarray) -> np.ndarray:
        own = act(obs)
        segment.append(env.wp_index.copy())
        owns.append(own.reshape(W, A, -1))
        labels.append(np.clip(labeller.act(obs), -1.0, 1.0).reshape(W, A, -1))
        return own

    ep = rollout(env, act_and_label)
    own, label = np.stack(owns), np.stack(labels)  # (T, W, A, action size)
    alive = np.arange(len(own))[:, None] < ep.length[None, :]
    live = np.broadcast_to(alive[..., None], alive.shape + (A,))
    return Flight(
        ep.dt, ep.scene["n_waypoints"], np.stack(segment), ((own - label) ** 2).sum(-1),
        own[live], label[live], alive, ep.reason, ep.length, ep.waypoints_passed,
    )  # fmt: skip


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--run", required=True, type=Path, help="a training's run dir")
    parser.add_argument("--case", default="columns", help="a case of suite=heldout")
    parser.add_argument("--episodes", type=int, default=100)
    parser.add_argument("--teacher", default="planner", help="controller plugin")
    args = parser.parse_args()

    from swarmkit.core.episode import END_REASONS, SUCCESS

    f = fly(args.run, args.case, args.episodes, args.teacher)
    n_wp, segment, error, reason = f.n_waypoints, f.segment, f.error, f.reason
    tally = Counter(zip(n_wp.tolist(), (reason == SUCCESS).tolist()))
    print(f"{args.case}, {args.episodes} episodes: success {np.mean(reason == SUCCESS):.2f}")
    for k in sorted(set(n_wp.tolist())):
        wins, total = tally[(k, True)], tally[(k, True)] + tally[(k, False)]
        print(f"  tracks of {k} waypoint(s): {wins} of {total}")

    print(f"each action entry, the policy's against {args.teacher}'s in the same states:")
    for d in range(f.own.shape[1]):
        own, label = f.own[:, d], f.labels[:, d]
        corr = np.corrcoef(own, label)[0, 1] if own.std() > 0 and label.std() > 0 else np.nan
        print(
            f"  entry {d}: variance {own.var():.5f} against {label.var():.5f}, "
            f"correlation {corr:.2f}"
        )
    live = np.broadcast_to(f.alive[..., None], segment.shape)
    print(f"squared action error against {args.teacher} (agent-steps):")
    lead = segment.max(-1, keepdims=True)
    split = np.broadcast_to(lead != segment.min(-1, keepdims=True), segment.shape)
    ahead = segment == lead
    for s in range(int(segment[live].max()) + 1):
        m = live & (segment == s)
        together = m & ~split
        alone = f"{error[together].mean():.4f} ({together.sum()})" if together.any() else "none"
        print(f"  segment {s + 1}: {error[m].mean():.4f} ({m.sum()}); swarm together {alone}")
    for name, m in (
        ("together", live & ~split),
        ("split, agents ahead", live & split & ahead),
        ("split, agents behind", live & split & ~ahead),
    ):
        print(f"  {name}: {error[m].mean():.4f} ({m.sum()})")
    print("failures (segment of each agent at the end):")
    for w in np.flatnonzero(reason != SUCCESS):
        print(
            f"  world {w}: {END_REASONS[reason[w]]} at {f.end_step[w] * f.dt:.1f} s, "
            f"{n_wp[w]} waypoint(s), segments {(f.end_segments[w] + 1).tolist()}"
        )


if __name__ == "__main__":
    main()

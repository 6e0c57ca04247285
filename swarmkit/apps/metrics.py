"""Swarm flight metrics of the thesis's chapter 5 on recorded trajectories.

Trajectories are arrays ``(T, A, 3)`` of one episode (positions or velocities per step).
"""

from __future__ import annotations

import numpy as np


def order(velocities: np.ndarray, eps: float = 1e-9) -> np.ndarray:
    """eq. 5.1: mean cosine between the velocities of every ordered pair, per step.

    ``velocities`` (T, A, 3) -> (T,) in [-1, 1]. An agent at rest has no direction and
    contributes 0 to its pairs. With fewer than two agents the order is 1.
    """
    v = np.asarray(velocities, dtype=np.float64)
    n = v.shape[1]
    if n < 2:
        return np.ones(v.shape[0])
    speed = np.linalg.norm(v, axis=-1, keepdims=True)
    unit = np.where(speed > eps, v / np.maximum(speed, eps), 0.0)
    total = unit.sum(axis=1)
    # sum_{i != j} u_i . u_j = |sum u|^2 - sum |u_i|^2
    pair_sum = np.einsum("td,td->t", total, total) - np.einsum("tad,tad->t", unit, unit)
    return pair_sum / (n * (n - 1))


def pairwise_distances(positions: np.ndarray) -> np.ndarray:
    """Distances between every pair of agents per step: (T, A, 3) -> (T, A (A - 1) / 2)."""
    p = np.asarray(positions, dtype=np.float64)
    i, j = np.triu_indices(p.shape[1], k=1)
    return np.linalg.norm(p[:, i] - p[:, j], axis=-1)


def track_progress(
    positions: np.ndarray, wp_index: np.ndarray, start: np.ndarray, waypoints: np.ndarray
) -> np.ndarray:
    """Distance travelled toward the goal as a fraction of the track, per agent.

    The track is the polyline start -> waypoint 1 -> ...; an agent that has passed ``k``
    waypoints has covered the first ``k`` segments plus how much closer it got to the
    next waypoint on the current one (never negative). ``positions`` (A, 3) at the end
    of the episode, ``wp_index`` (A,) waypoints passed.
    """
    pts = np.vstack([np.asarray(start, dtype=np.float64)[None], waypoints])
    seg = np.linalg.norm(np.diff(pts, axis=0), axis=1)
    total = seg.sum()
    done = np.concatenate([[0.0], np.cumsum(seg)])
    k = np.asarray(wp_index, dtype=np.int64)
    kk = np.minimum(k, len(seg) - 1)
    remaining = np.linalg.norm(np.asarray(positions, dtype=np.float64) - pts[kk + 1], axis=-1)
    out = (done[kk] + np.clip(seg[kk] - remaining, 0.0, seg[kk])) / total
    return np.where(k >= len(seg), 1.0, out)

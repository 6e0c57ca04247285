"""The Numba building blocks that every built-in sensor shares.

Per-agent kernels for the parts common to all observations: rotation matrix, heading,
waypoint, neighbours. The sensor contract (``Sensor``, ``Component``) lives in
:mod:`swarmkit.core.sensor` and is re-exported here.
"""

from __future__ import annotations

import math

import numba as nb
import numpy as np

from swarmkit.core.dynamics import yaw_of  # noqa: F401  (the sensors read it from here)
from swarmkit.core.sensor import NO_NOISE3, NO_NOISE4, Component, Sensor

__all__ = ["NO_NOISE3", "NO_NOISE4", "Component", "Sensor"]


# -- kernel building blocks -----------------------------------------------------------


@nb.njit(cache=True, inline="always")
def write_rotation(qw, qx, qy, qz, out, o):
    """Write R(q) body->world, row-major, into ``out[o:o+9]``; q need not be unit."""
    n2 = qw * qw + qx * qx + qy * qy + qz * qz
    s = 2.0 / n2 if n2 > 0.0 else 0.0
    out[o + 0] = 1.0 - s * (qy * qy + qz * qz)
    out[o + 1] = s * (qx * qy - qw * qz)
    out[o + 2] = s * (qx * qz + qw * qy)
    out[o + 3] = s * (qx * qy + qw * qz)
    out[o + 4] = 1.0 - s * (qx * qx + qz * qz)
    out[o + 5] = s * (qy * qz - qw * qx)
    out[o + 6] = s * (qx * qz - qw * qy)
    out[o + 7] = s * (qy * qz + qw * qx)
    out[o + 8] = 1.0 - s * (qx * qx + qy * qy)


@nb.njit(cache=True, inline="always")
def write_waypoint(state, waypoint, informed, w, a, out, o, reach):
    """Waypoint relative position (world frame), shortened to at most ``reach`` m along
    its own direction; zeros for uninformed agents."""
    if not informed[w, a]:
        for d in range(3):
            out[o + d] = 0.0
        return
    dx = waypoint[w, a, 0] - state[w, a, 0]
    dy = waypoint[w, a, 1] - state[w, a, 1]
    dz = waypoint[w, a, 2] - state[w, a, 2]
    norm = math.sqrt(dx * dx + dy * dy + dz * dz)
    s = reach / norm if norm > reach else 1.0
    out[o] = dx * s
    out[o + 1] = dy * s
    out[o + 2] = dz * s


@nb.njit(cache=True, inline="always")
def write_neighbours(
    state, w, a, noise, nearest, rel, dist, order, out, o, k_out, pad_x, pad_y, o_vel=-1
):
    """Write p_j - p_i (world frame, m) of ``k_out`` other agents into ``out[o:]``, and
    with ``o_vel >= 0`` their v_j - v_i (world frame, m/s, noise-free) in the same order
    into ``out[o_vel:]``.

    ``nearest`` orders them by (noisy) distance, nearest first, ties by index; otherwise
    by agent index. With fewer than ``k_out`` others the missing slots hold the far point
    ``(pad_x, pad_y, 0)`` and a zero velocity. ``rel`` (A, 3), ``dist`` (A,) and ``order``
    (A,) are scratch.
    """
    n = state.shape[1]
    noisy = noise.shape[0] > 0
    m = 0
    for j in range(n):
        if j == a:
            continue
        s = 0.0
        for d in range(3):
            r = state[w, j, d] - state[w, a, d]
            if noisy:
                r += noise[w, a, j, d]
            rel[m, d] = r
            s += r * r
        dist[m] = s
        # Insertion keeps the sort stable, so equal distances stay in index order.
        k = m
        if nearest:
            while k > 0 and dist[order[k - 1]] > s:
                order[k] = order[k - 1]
                k -= 1
        order[k] = m
        m += 1
    for k in range(min(m, k_out)):
        for d in range(3):
            out[o + 3 * k + d] = rel[order[k], d]
    for k in range(m, k_out):
        out[o + 3 * k] = pad_x
        out[o + 3 * k + 1] = pad_y
        out[o + 3 * k + 2] = 0.0
    if o_vel < 0:
        return
    for k in range(min(m, k_out)):
        j = order[k] + (1 if order[k] >= a else 0)  # the others skip agent a
        for d in range(3):
            out[o_vel + 3 * k + d] = state[w, j, 3 + d] - state[w, a, 3 + d]
    for k in range(m, k_out):
        for d in range(3):
            out[o_vel + 3 * k + d] = 0.0


def neighbour_velocities(observed: bool, k_neighbours: int) -> tuple[Component, ...]:
    """The block of v_j - v_i of the listed others, when the sensor observes them."""
    if not observed:
        return ()
    return (Component("neighbour_velocities", 3 * k_neighbours, "world", "m/s", vector=3),)


def neighbour_count(n_neighbours: int | None, n_agents: int) -> int:
    """The neighbours an observation holds: ``n_neighbours``, or every other agent."""
    return n_agents - 1 if n_neighbours is None else int(n_neighbours)


# -- frames ---------------------------------------------------------------------------

FRAMES = ("world", "heading")


class ObservationFrame:
    """The frame a sensor's observation is written in, and the pass that puts it there.

    Built from the sensor's world-frame ``components`` and its ``frame`` param:
    ``components`` is what the observation holds in that frame (the blocks of relative
    world-frame vectors relabelled ``heading``, the ``rotation`` block ``body->heading``),
    and :meth:`apply` turns a filled observation from the world frame into it (nothing
    in the world frame). Turned: the (x, y) of each vector of a block with
    ``Component.vector`` 2 or 3; the rest (ranges, an absolute position) stays as it is.
    The yaw comes from the block named ``rotation``, which a heading frame needs.
    """

    def __init__(self, components: tuple[Component, ...], frame: str) -> None:
        self.frame = frame
        offsets, start, rot = [], 0, -1
        for c in components:
            if c.name == "rotation":
                rot = start
            elif c.vector:
                if c.frame != "world" or c.vector not in (2, 3) or c.size % c.vector:
                    raise ValueError(
                        f"observation block {c.name!r}: vectors of {c.vector} entries in "
                        f"{c.size} entries, frame {c.frame!r}; a turned block holds whole "
                        f"world-frame vectors of 2 or 3 entries"
                    )
                offsets.extend(range(start, start + c.size, c.vector))
            start += c.size
        self.rotation, self.pairs = rot, np.asarray(offsets, dtype=np.int64)
        self.components = components
        if frame != "world":
            if rot < 0:
                raise ValueError("a heading frame reads the yaw from a 'rotation' block")
            relabel = {"world": "heading", "body->world": "body->heading"}
            self.components = tuple(
                c._replace(frame=relabel.get(c.frame, c.frame))
                if c.vector or c.name == "rotation"
                else c
                for c in components
            )

    def apply(self, out: np.ndarray) -> None:
        """Turn the observation ``out`` (W, A, D), filled in the world frame, into this frame."""
        if self.frame == "heading":
            rotate_into_heading(out, self.rotation, self.pairs)


@nb.njit(cache=True, parallel=True)
def rotate_into_heading(out, rot, pairs):
    """Turn each agent's observation ``out`` (W, A, D) about the vertical into its heading
    frame: x along the body's forward axis projected on the horizontal plane, z up.

    The yaw is read from the observation's own rotation block at ``rot`` (R body->world,
    row-major: yaw = atan2(R10, R00)); rows 0 and 1 of that block and the (x, y) at each
    offset in ``pairs`` are rotated by -yaw, z entries kept. The rotation block then holds
    roll and pitch alone (its R10 is 0), and a swarm's observation is the same however
    its world is turned about the vertical.
    """
    n_worlds, n_agents = out.shape[0], out.shape[1]
    for w in nb.prange(n_worlds):
        for a in range(n_agents):
            # float32 throughout, as the observation is
            r00, r10 = out[w, a, rot], out[w, a, rot + 3]
            norm = math.sqrt(r00 * r00 + r10 * r10)
            if norm > 1e-9:
                c, s = r00 / norm, r10 / norm
            else:
                c, s = np.float32(1.0), np.float32(0.0)
            for col in range(3):
                x, y = out[w, a, rot + col], out[w, a, rot + 3 + col]
                out[w, a, rot + col] = c * x + s * y
                out[w, a, rot + 3 + col] = c * y - s * x
            for k in range(pairs.shape[0]):
                i = pairs[k]
                x, y = out[w, a, i], out[w, a, i + 1]
                out[w, a, i] = c * x + s * y
                out[w, a, i + 1] = c * y - s * x

"""Helpers that the built-in dynamics models share: attitude from yaw, rotation matrices.

The dynamics contract (``Dynamics`` and the common state layout) lives in
:mod:`swarmkit.core.dynamics` and is re-exported here.
"""

from __future__ import annotations

import numpy as np

from swarmkit.core.dynamics import (
    BODY_RATES,
    KINEMATIC_DIM,
    POSITION,
    QUATERNION,
    VELOCITY,
    Dynamics,
)

__all__ = ["BODY_RATES", "KINEMATIC_DIM", "POSITION", "QUATERNION", "VELOCITY", "Dynamics"]


def yaw_quaternion(yaw: np.ndarray) -> np.ndarray:
    """Unit quaternions (n, 4) w, x, y, z of a pure rotation by ``yaw`` (n,) rad about z."""
    yaw = np.asarray(yaw, dtype=np.float64).reshape(-1)
    q = np.zeros((yaw.shape[0], 4))
    q[:, 0] = np.cos(0.5 * yaw)
    q[:, 3] = np.sin(0.5 * yaw)
    return q


def rotation_matrices(q: np.ndarray) -> np.ndarray:
    """Rotation matrices R(q) (n, 3, 3), body -> world, of unit quaternions ``q`` (n, 4)."""
    q = np.asarray(q, dtype=np.float64).reshape(-1, 4)
    w, x, y, z = q[:, 0], q[:, 1], q[:, 2], q[:, 3]
    r = np.empty((q.shape[0], 3, 3))
    r[:, 0, 0] = 1.0 - 2.0 * (y * y + z * z)
    r[:, 0, 1] = 2.0 * (x * y - w * z)
    r[:, 0, 2] = 2.0 * (x * z + w * y)
    r[:, 1, 0] = 2.0 * (x * y + w * z)
    r[:, 1, 1] = 1.0 - 2.0 * (x * x + z * z)
    r[:, 1, 2] = 2.0 * (y * z - w * x)
    r[:, 2, 0] = 2.0 * (x * z - w * y)
    r[:, 2, 1] = 2.0 * (y * z + w * x)
    r[:, 2, 2] = 1.0 - 2.0 * (x * x + y * y)
    return r

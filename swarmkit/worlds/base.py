"""Helpers that the column worlds share: the mesh of a set of vertical cylinders.

The world contract itself (World, Track, Waypoint, Esdf) lives in :mod:`swarmkit.core.world`
and is re-exported here, where plugin authors found it before.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

from swarmkit.core.world import (
    Esdf,
    Track,
    Waypoint,
    World,
    column_distance,
    column_sdf,
    esdf_lookup,
    esdf_point,
)

if TYPE_CHECKING:
    import trimesh

__all__ = [
    "Esdf",
    "Track",
    "Waypoint",
    "World",
    "column_distance",
    "column_sdf",
    "columns_mesh",
    "esdf_lookup",
    "esdf_point",
]


def columns_mesh(columns: np.ndarray, sections: int = 24) -> trimesh.Trimesh:
    """A ``trimesh.Trimesh`` of capped vertical cylinders, for drawing column worlds.

    One template cylinder is scaled and moved with numpy, so a few hundred columns
    cost milliseconds; the ESDF of such worlds comes from :func:`column_sdf`, not
    from this mesh.
    """
    import trimesh

    cols = np.asarray(columns, dtype=np.float64).reshape(-1, 5)
    if len(cols) == 0:
        return trimesh.Trimesh(np.zeros((0, 3)), np.zeros((0, 3), dtype=np.int64))
    unit = trimesh.creation.cylinder(radius=1.0, height=1.0, sections=sections)
    v0 = unit.vertices  # z in [-0.5, 0.5]
    f0 = unit.faces
    n, nv = len(cols), len(v0)
    verts = np.empty((n, nv, 3))
    verts[:, :, 0] = cols[:, None, 0] + cols[:, None, 2] * v0[None, :, 0]
    verts[:, :, 1] = cols[:, None, 1] + cols[:, None, 2] * v0[None, :, 1]
    mid = 0.5 * (cols[:, 3] + cols[:, 4])
    height = cols[:, 4] - cols[:, 3]
    verts[:, :, 2] = mid[:, None] + height[:, None] * v0[None, :, 2]
    faces = f0[None, :, :] + nv * np.arange(n)[:, None, None]
    return trimesh.Trimesh(verts.reshape(-1, 3), faces.reshape(-1, 3), process=False)

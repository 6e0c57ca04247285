"""Shared test setup: a persistent Numba cache so kernels compile once per machine."""

from __future__ import annotations

import os
from pathlib import Path

os.environ.setdefault("NUMBA_CACHE_DIR", str(Path.home() / ".cache" / "swarmkit" / "numba"))


import pytest  # noqa: E402


@pytest.fixture(scope="session")
def mesh_world_overrides(tmp_path_factory) -> list[str]:
    """Overrides for a `mesh` world: a box beside a straight 6 m track, from an STL file."""
    import trimesh

    path = tmp_path_factory.mktemp("mesh") / "box.stl"
    box = trimesh.creation.box(extents=(1.0, 1.0, 2.0))
    box.apply_translation((3.0, 3.5, 1.0))
    box.export(path)
    track = (
        "{waypoints:[{position:[6,0,1.5],radius:1.5}],starts:[[0,0,1.5],[0,1.5,1.5],[0,-1.5,1.5]]}"
    )
    return [
        "world=mesh",
        f"world.path={path}",
        f"+world.tracks.t={track}",
        "world.track=t",
        "world.bounds_lo=[-3,-6,0]",
        "world.bounds_hi=[10,6,4]",
        "world.floor_z=0",
    ]


@pytest.fixture(scope="session")
def two_maps(tmp_path_factory):
    """Two 20 x 20 m floors with a 2 x 2 x 4 m block: at (5, 5) in one, (-5, -5) in the other."""
    import trimesh

    folder = tmp_path_factory.mktemp("bank")
    paths = []
    for name, centre in (("north", (5.0, 5.0)), ("south", (-5.0, -5.0))):
        # The corners keep every map's bounding box the same.
        parts = [trimesh.creation.box(extents=(2.0, 2.0, 4.0))]
        parts[0].apply_translation((*centre, 2.0))
        for cx in (-9.5, 9.5):
            for cy in (-9.5, 9.5):
                post = trimesh.creation.box(extents=(0.2, 0.2, 4.0))
                post.apply_translation((cx, cy, 2.0))
                parts.append(post)
        mesh = trimesh.util.concatenate(parts)
        path = folder / f"{name}.stl"
        mesh.export(path)
        paths.append(str(path))
    return paths

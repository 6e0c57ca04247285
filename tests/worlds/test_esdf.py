"""ESDF building and caching: mesh fields against trimesh's exact distance, column
fields against the analytic kernel, the disk cache and the mesh-file checks."""

from __future__ import annotations

import time

import numpy as np
import pytest
import trimesh

from swarmkit.core.errors import ConfigError
from swarmkit.worlds import esdf as E
from swarmkit.worlds.base import Esdf, column_sdf


@pytest.fixture(autouse=True)
def cache(tmp_path, monkeypatch):
    d = tmp_path / "cache"
    monkeypatch.setenv("SWARMKIT_CACHE_DIR", str(d))
    return d


def exact_sdf(mesh, points):
    """trimesh's exact signed distance, with swarmkit's sign (negative inside)."""
    return -trimesh.proximity.signed_distance(mesh, points)


def build(mesh, spacing=0.05, pad=0.5, **kw):
    m = E.prepare_mesh(mesh, "test")
    return m, E.mesh_esdf(m, m.bounds[0] - pad, m.bounds[1] + pad, spacing, **kw)


# -- mesh fields ---------------------------------------------------------------------


def test_box_reads_known_distances():
    # 2 x 2 x 2 box at the origin: the centre is 1 m deep, 0.5 m beyond a face is +0.5.
    _, e = build(trimesh.creation.box((2.0, 2.0, 2.0)))
    d = e.sdf(np.array([[0, 0, 0], [0.5, 0, 0], [1.5, 0, 0], [0, 0, -1.25], [0.3, 0.2, 0.1]]))
    np.testing.assert_allclose(d, [-1.0, -0.5, 0.5, 0.25, -0.7], atol=1e-5)


@pytest.mark.parametrize("shape", ["box", "sphere", "torus"])
def test_mesh_esdf_within_one_cell_of_exact(shape):
    mesh = {
        "box": trimesh.creation.box((2.0, 1.0, 1.5)),
        "sphere": trimesh.creation.icosphere(4, radius=1.0),
        "torus": trimesh.creation.torus(1.0, 0.3, major_sections=64, minor_sections=32),
    }[shape]
    h = 0.05
    m, e = build(mesh, h)
    p = np.random.default_rng(0).uniform(e.origin, e.upper, (1500, 3))
    err = np.abs(e.sdf(p) - exact_sdf(m, p))
    assert err.max() < h
    # nodes within the exact band carry the exact distance
    idx = np.argwhere(np.abs(e.values) < 2.5 * h)[::7]
    nodes = e.origin + h * idx
    np.testing.assert_allclose(e.values[tuple(idx.T)], exact_sdf(m, nodes), atol=1e-5)


@pytest.mark.parametrize("shape", ["box", "sphere"])
def test_mesh_esdf_within_2mm_near_surfaces(shape):
    h = 0.05
    mesh = (
        trimesh.creation.box((2.0, 2.0, 2.0))
        if shape == "box"
        else (trimesh.creation.icosphere(4, radius=1.0))
    )
    m, e = build(mesh, h)
    rng = np.random.default_rng(1)
    s, face = trimesh.sample.sample_surface(m, 1500, seed=2)
    q = s + m.face_normals[face] * rng.uniform(-h, h, (len(s), 1))
    if shape == "box":
        # Along edges and corners the field has a kink that trilinear interpolation
        # rounds off by up to h / 4; near the faces it is linear and read exactly.
        q = q[np.sort(np.abs(q), axis=1)[:, 1] < 1.0 - 2 * h]
    err = np.abs(e.sdf(q) - exact_sdf(m, q))
    assert err.max() < 2e-3


def test_inside_is_negative_and_outside_positive():
    m, e = build(trimesh.creation.torus(1.0, 0.3), 0.05)
    d = e.sdf(np.array([[1.0, 0, 0], [0, -1.0, 0], [0, 0, 0], [0, 0, 0.6], [2.0, 0, 0]]))
    assert d[0] < -0.25 and d[1] < -0.25  # in the tube, 0.3 m from its wall
    np.testing.assert_allclose(d[2:], [0.7, np.hypot(1.0, 0.6) - 0.3, 0.7], atol=0.01)


def test_overlapping_bodies_and_cavities():
    # Two overlapping boxes (their union is solid) and a hollow box: a 2 m cube with a
    # 1 m cube cavity, wound inwards.
    a = trimesh.creation.box((1, 1, 1))
    b = trimesh.creation.box((1, 1, 1))
    b.apply_translation((0.5, 0, 0))
    outer = trimesh.creation.box((2, 2, 2))
    inner = trimesh.creation.box((1, 1, 1))
    inner.invert()
    for part in (outer, inner):
        part.apply_translation((4, 0, 0))
    mesh = trimesh.util.concatenate([a, b, outer, inner])
    m = E.prepare_mesh(mesh, "parts")
    e = E.mesh_esdf(m, (-1.5, -1.5, -1.5), (5.5, 1.5, 1.5), 0.05)
    d = e.sdf(np.array([[0.25, 0, 0], [4, 0, 0], [4.75, 0, 0], [5.25, 0, 0]]))
    assert d[0] < -0.2  # inside both boxes
    np.testing.assert_allclose(d[1:], [0.5, -0.25, 0.25], atol=1e-4)  # cavity, wall, outside


# -- cache -----------------------------------------------------------------------------


def test_cache_second_build_loads_from_disk(cache):
    m = E.prepare_mesh(trimesh.creation.icosphere(3), "sphere")
    lo, hi = m.bounds[0] - 0.5, m.bounds[1] + 0.5
    first = E.mesh_esdf(m, lo, hi, 0.04)
    assert not first.meta["from_cache"]
    # Written atomically: the one file, no temporary one beside it.
    assert [f.name for f in (cache / "esdf").iterdir()] == [f"{first.meta['key']}.npz"]
    t0 = time.perf_counter()
    second = E.mesh_esdf(m, lo, hi, 0.04)
    assert time.perf_counter() - t0 < 1.0
    assert second.meta["from_cache"]
    np.testing.assert_array_equal(first.values, second.values)
    np.testing.assert_array_equal(first.origin, second.origin)
    # another spacing is another key, built anew
    third = E.mesh_esdf(m, lo, hi, 0.05)
    assert third.meta["key"] != first.meta["key"] and not third.meta["from_cache"]
    shape = E.grid_shape(lo, hi, 0.04)
    assert E.mesh_cache_key(m, lo, 0.04, shape) != E.mesh_cache_key(m, lo, 0.05, shape)
    moved = m.copy()
    moved.apply_translation((0.01, 0, 0))
    assert E.mesh_cache_key(moved, lo, 0.04, shape) != E.mesh_cache_key(m, lo, 0.04, shape)


@pytest.mark.parametrize("damage", ["foreign", "truncated"])
def test_unreadable_cache_file_is_rebuilt_with_a_warning(cache, caplog, damage):
    cols = np.array([[1.0, 1.0, 0.3, -1.0, 3.0]])
    e = E.column_esdf(cols, (0, 0, 0), (2, 2, 2), 0.1)
    path = E.cache_path(e.meta["key"])
    whole = path.read_bytes()
    path.write_bytes(b"not a zip file" if damage == "foreign" else whole[: len(whole) // 2])
    with caplog.at_level("WARNING", logger=E.__name__):
        again = E.column_esdf(cols, (0, 0, 0), (2, 2, 2), 0.1)
    assert not again.meta["from_cache"]
    np.testing.assert_array_equal(again.values, e.values)
    (record,) = caplog.records
    assert record.getMessage().startswith(f"unreadable ESDF cache file {path} (")
    assert record.getMessage().endswith("): building it again")
    # The rebuilt field replaced the damaged file.
    cached = E.column_esdf(cols, (0, 0, 0), (2, 2, 2), 0.1)
    assert cached.meta["from_cache"]
    np.testing.assert_array_equal(cached.values, e.values)


def test_cache_dir_defaults_to_home(monkeypatch):
    monkeypatch.delenv("SWARMKIT_CACHE_DIR")
    assert E.cache_dir().parts[-2:] == (".cache", "swarmkit")


# -- columns and constant fields ---------------------------------------------------------


def test_column_esdf_equals_analytic_kernel_at_nodes():
    rng = np.random.default_rng(3)
    cols = np.column_stack(
        [
            rng.uniform(0, 10, 30),
            rng.uniform(0, 10, 30),
            rng.uniform(0.1, 0.5, 30),
            rng.uniform(-1, 1, 30),
            rng.uniform(1.5, 4, 30),
        ]
    )
    e = E.column_esdf(cols, (0, 0, 0), (10, 10, 3), 0.1)
    idx = np.argwhere(np.ones(e.shape, dtype=bool))[::13]
    exact = np.empty(len(idx))
    column_sdf(cols, e.origin + 0.1 * idx, exact)
    np.testing.assert_allclose(e.values[tuple(idx.T)], exact, atol=1e-6)


def test_point_one_metre_from_a_column_axis_reads_one_minus_radius():
    cols = np.array([[2.0, 3.0, 0.2, -1.0, 5.0]])
    e = E.column_esdf(cols, (0, 0, 0), (6, 6, 4), 0.1)
    d = e.sdf(
        np.array(
            [
                [3.0, 3.0, 1.0],
                [2.0 + np.sqrt(0.5), 3.0 + np.sqrt(0.5), 1.23],
                [2.0, 3.0, 2.0],
                [2.1, 3.0, 2.0],
            ]
        )
    )
    np.testing.assert_allclose(d[:2], 0.8, atol=5e-3)
    np.testing.assert_allclose(d[2:], [-0.2, -0.1], atol=1e-6)  # inside: to the wall


def test_constant_esdf_and_grid_shape():
    e = E.constant_esdf((-1, -2, 0), (3, 2, 1))
    assert e.shape == (2, 2, 2)
    np.testing.assert_allclose(e.sdf(np.array([[0, 0, 0.5], [2.9, 1.9, 0.9]])), E.FAR)
    assert E.grid_shape((0, 0, 0), (1.0, 0.95, 0.0), 0.1) == (11, 11, 2)
    with pytest.raises(ValueError, match="at least 2 nodes"):
        Esdf(np.zeros(3), 0.1, np.zeros((1, 3, 3)))


# -- mesh files --------------------------------------------------------------------------


def test_load_mesh_reads_every_supported_format(tmp_path):
    box = trimesh.creation.box((1, 2, 3))
    for ext in (".obj", ".stl", ".ply", ".glb", ".off"):
        path = tmp_path / f"box{ext}"
        box.export(path)
        m = E.load_mesh(path)
        np.testing.assert_allclose(m.extents, [1, 2, 3], atol=1e-6)


def test_load_mesh_errors_name_the_file(tmp_path):
    with pytest.raises(ConfigError, match=r"world.path='.*nope.stl': mesh file not found"):
        E.load_mesh(tmp_path / "nope.stl", "world.path")
    (tmp_path / "a.dae").write_text("<collada/>")
    with pytest.raises(ConfigError, match=r"unsupported mesh format '.dae'; allowed: .obj .stl"):
        E.load_mesh(tmp_path / "a.dae")
    (tmp_path / "bad.stl").write_bytes(b"solid x\n garbage \x00\x01")
    with pytest.raises(ConfigError, match="bad.stl.*(no triangles|cannot read)"):
        E.load_mesh(tmp_path / "bad.stl")
    (tmp_path / "empty.obj").write_text("")
    with pytest.raises(ConfigError, match="empty.obj.*no triangles"):
        E.load_mesh(tmp_path / "empty.obj")
    (tmp_path / "bad.ply").write_bytes(
        b"ply\nformat binary_little_endian 1.0\n"
        b"element vertex 10\nproperty float x\nend_header\n\x00"
    )
    with pytest.raises(ConfigError, match="bad.ply.*cannot read"):
        E.load_mesh(tmp_path / "bad.ply")
    # Vertices but no faces: a point cloud is no obstacle.
    (tmp_path / "points.obj").write_text("v 0 0 0\nv 1 0 0\nv 0 1 0\n")
    with pytest.raises(ConfigError, match="points.obj.*no triangles"):
        E.load_mesh(tmp_path / "points.obj")
    # A NaN coordinate in an otherwise closed tetrahedron.
    tet = "v 0 0 0\nv 1 0 0\nv 0 1 0\nv 0 0 nan\nf 1 3 2\nf 1 2 4\nf 2 3 4\nf 3 1 4\n"
    (tmp_path / "nan.obj").write_text(tet)
    with pytest.raises(ConfigError, match="nan.obj'?: the mesh has non-finite vertex"):
        E.load_mesh(tmp_path / "nan.obj")


def test_open_mesh_is_repaired_or_refused():
    box = trimesh.creation.box((1, 1, 1))
    box.update_faces(np.arange(1, len(box.faces)))  # one triangle missing
    assert not box.is_watertight
    fixed = E.prepare_mesh(box, "box.stl")
    assert fixed.is_watertight and fixed.volume == pytest.approx(1.0)
    sphere = trimesh.creation.icosphere(2)
    sphere.update_faces(np.arange(30, len(sphere.faces)))  # a large hole
    with pytest.raises(
        ConfigError,
        match=r"'sphere.stl': the mesh is not closed .* must be "
        r"closed \(watertight\)",
    ):
        E.prepare_mesh(sphere, "sphere.stl")


def test_inverted_mesh_is_turned_outwards():
    box = trimesh.creation.box((2, 2, 2))
    box.invert()
    m, e = build(box)
    assert m.volume > 0
    assert e.sdf(np.zeros((1, 3)))[0] == pytest.approx(-1.0, abs=1e-5)


def test_mesh_builder_agrees_with_the_analytic_column_field():
    # The same 100 columns as a 48-sided mesh and as primitives: outside the columns
    # the two fields differ by the polygon's flats (0.4 mm) and less than 1 cm at worst.
    from swarmkit.core.registry import WORLDS
    from swarmkit.worlds.base import columns_mesh

    w = WORLDS.build("random_columns", {}, "world", agent_radius=0.3, n_agents=4)
    m = E.prepare_mesh(columns_mesh(w.columns, sections=48), "columns")
    e = E.mesh_esdf(m, w.bounds_lo, w.bounds_hi, w.esdf.spacing)
    free = w.esdf.values > 0.05
    err = np.abs(e.values - w.esdf.values)[free]
    assert err.max() < 0.01 and np.quantile(err, 0.99) < 5e-4
    assert np.all(e.values[w.esdf.values < -0.01] < 0)  # inside agrees in sign


@pytest.mark.slow
def test_forest_sized_mesh_esdf_and_cache():
    from swarmkit.core.registry import WORLDS
    from swarmkit.worlds.base import columns_mesh

    w = WORLDS.build("forest", {}, "world", agent_radius=0.3, n_agents=4)
    m = E.prepare_mesh(columns_mesh(w.columns, sections=32), "forest")
    e = E.mesh_esdf(m, w.bounds_lo, w.bounds_hi, 0.1)  # 561 x 561 x 51 nodes
    free = w.esdf.values > 0.05
    assert np.abs(e.values - w.esdf.values)[free].max() < 0.01
    t0 = time.perf_counter()
    assert E.mesh_esdf(m, w.bounds_lo, w.bounds_hi, 0.1).meta["from_cache"]
    assert time.perf_counter() - t0 < 1.0
